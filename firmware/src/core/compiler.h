// Compiler attributes of the core: out-of-line encode paths, and the barrier of the sample ring.
#pragma once

// With -flto everything inlines into Device::poll, whose frame then holds every encode buffer
// at once (simavr measured 766 bytes of stack). Out of line, only one is live at a time.
#if defined(__GNUC__)
#define JAMRIG_NOINLINE __attribute__((noinline))
#else
#define JAMRIG_NOINLINE
#endif

// Keeps the compiler from moving memory accesses across it (the sample ring's hand-over between
// the sampling interrupt and the control loop; an 8-bit store is atomic on the AVR).
#if defined(__GNUC__)
#define JAMRIG_BARRIER() __asm__ __volatile__("" ::: "memory")
#else
#define JAMRIG_BARRIER()
#endif
