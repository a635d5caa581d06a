// The six-phase cycle state machine: each phase bracketed by PHASE_EVENTs, every wait bounded.
#include "cycle.h"

#include "config.h"
#include "device.h"

namespace jamrig {
namespace core {

void Cycle::start(Device& d, const proto::CycleParams& p, uint32_t now_us) {
  p_ = p;
  phase_ = proto::Phase::idle;
  peak_counts_ = 0;
  peak_pos_ = 0;
  enter(d, proto::Phase::home, now_us);
}

void Cycle::enter(Device& d, proto::Phase ph, uint32_t now_us) {
  if (phase_ != proto::Phase::idle) d.phase_event(phase_, false);
  phase_ = ph;
  d.phase_event(ph, true);
  step_ = Step::run;
  step_start_us_ = now_us;
  switch (ph) {
    case proto::Phase::home:
      d.start_home();
      break;
    case proto::Phase::tare:
      d.start_tare();
      break;
    case proto::Phase::condition:
      left_ = p_.conditioning_pulses;
      if (left_ > 0) {
        d.set_vacuum_target(p_.conditioning_pa);
        wait_.start(now_us, d.cfg_.pressure_timeout_ms);
        step_ = Step::pump;
      }
      break;
    case proto::Phase::approach:
      // poll() checks the travel and starts the move.
      break;
    case proto::Phase::jam:
      d.set_vacuum_target(p_.target_vacuum_pa);
      left_ = p_.reapply_count;
      if (p_.target_vacuum_pa == 0) {
        step_ = Step::settle;
      } else {
        wait_.start(now_us, d.cfg_.pressure_timeout_ms);
        step_ = Step::pump;
      }
      break;
    case proto::Phase::lift: {
      int32_t pos = d.hal_->step_position();
      int32_t target = pos - um_to_steps(int32_t(p_.lift_travel_um), d.cfg_.steps_per_mm);
      if (target < 0) target = 0;
      peak_counts_ = d.load_.counts();
      peak_pos_ = pos;
      d.start_move(target, p_.lift_speed_um_s);
      break;
    }
    case proto::Phase::idle:
      break;
  }
}

bool Cycle::wait_pressure(Device& d, uint32_t now_us, bool vent, FaultInfo& fault, bool& failed) {
  bool reached = vent ? d.vacuum_pa_ < int32_t(d.cfg_.pressure_tolerance_pa)
                      : d.regulator_.within(d.vacuum_pa_, d.cfg_.pressure_tolerance_pa);
  if (reached) return true;
  if (wait_.expired(now_us)) {
    fault.code = proto::FaultCode::pressure_timeout;
    fault.value_a = d.vacuum_pa_;
    fault.value_b = int32_t(d.regulator_.target());
    failed = true;
  }
  return false;
}

OpResult Cycle::poll(Device& d, uint32_t now_us, FaultInfo& fault) {
  bool failed = false;
  switch (phase_) {
    case proto::Phase::home:
    case proto::Phase::tare: {
      OpResult r = d.poll_op(phase_ == proto::Phase::home ? Device::Op::home : Device::Op::tare, fault);
      if (r == OpResult::done)
        enter(d, phase_ == proto::Phase::home ? proto::Phase::tare : proto::Phase::condition, now_us);
      if (r == OpResult::failed) return OpResult::failed;
      break;
    }
    case proto::Phase::condition:
      if (step_ == Step::run) {
        enter(d, proto::Phase::approach, now_us);
      } else if (step_ == Step::pump) {
        if (wait_pressure(d, now_us, false, fault, failed)) {
          step_ = Step::hold;
          step_start_us_ = now_us;
        }
      } else if (step_ == Step::hold) {
        if (uint32_t(now_us - step_start_us_) >= proto::device::kConditionHoldMs * 1000u) {
          d.set_vacuum_target(0);
          wait_.start(now_us, d.cfg_.pressure_timeout_ms);
          step_ = Step::vent;
        }
      } else if (step_ == Step::vent) {
        if (wait_pressure(d, now_us, true, fault, failed)) {
          if (--left_ > 0) {
            d.set_vacuum_target(p_.conditioning_pa);
            wait_.start(now_us, d.cfg_.pressure_timeout_ms);
            step_ = Step::pump;
          } else {
            enter(d, proto::Phase::approach, now_us);
          }
        }
      }
      break;
    case proto::Phase::approach:
      if (step_ == Step::run) {
        int32_t target = um_to_steps(int32_t(p_.approach_travel_um), d.cfg_.steps_per_mm);
        int32_t travel = um_to_steps(int32_t(d.cfg_.travel_um), d.cfg_.steps_per_mm);
        if (target > travel) {
          fault.code = proto::FaultCode::travel_limit;
          fault.value_a = target;
          fault.value_b = travel;
          return OpResult::failed;
        }
        d.start_move(target, p_.down_speed_um_s);
        step_ = Step::hold;
      } else if (!d.motion_.active(*d.hal_)) {
        enter(d, proto::Phase::jam, now_us);
      }
      break;
    case proto::Phase::jam:
      if (step_ == Step::pump) {
        if (wait_pressure(d, now_us, false, fault, failed)) {
          step_ = Step::settle;
          step_start_us_ = now_us;
        }
      } else if (uint32_t(now_us - step_start_us_) >= uint32_t(p_.settle_ms) * 1000u) {
        if (left_ > 0 && p_.target_vacuum_pa > 0) {
          --left_;
          wait_.start(now_us, d.cfg_.pressure_timeout_ms);
          step_ = Step::pump;
        } else {
          enter(d, proto::Phase::lift, now_us);
        }
      }
      break;
    case proto::Phase::lift:
      if (d.fresh_load_ && d.load_.counts() > peak_counts_) {
        peak_counts_ = d.load_.counts();
        peak_pos_ = d.hal_->step_position();
      }
      if (step_ == Step::run && !d.motion_.active(*d.hal_)) {
        // Lifted: vent, and leave the phase once the bag is below the tolerance (bounded).
        d.set_vacuum_target(0);
        wait_.start(now_us, d.cfg_.pressure_timeout_ms);
        step_ = Step::vent;
      } else if (step_ == Step::vent && wait_pressure(d, now_us, true, fault, failed)) {
        return OpResult::done;
      }
      break;
    case proto::Phase::idle:
      break;
  }
  return failed ? OpResult::failed : OpResult::running;
}

}  // namespace core
}  // namespace jamrig
