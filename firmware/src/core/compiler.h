// Compiler attributes of the core: keep the stack-hungry encode paths out of the control loop's frame.
#pragma once

// With -flto everything inlines into Device::poll, whose frame then holds every encode buffer
// at once (simavr measured 766 bytes of stack). Out of line, only one is live at a time.
#if defined(__GNUC__)
#define JAMRIG_NOINLINE __attribute__((noinline))
#else
#define JAMRIG_NOINLINE
#endif
