/* The rig as the streamer takes it (cli_stream.h). */
#include "cli/cli_stream.h"

tn_dev_channel tn_cli_stream_channel(const tn_rig_channel *c) {
  return (tn_dev_channel){(int)c->channel, c->zero, c->units_per_rad, c->min,
                          c->max};
}

tn_stream_joint tn_cli_stream_joint(const tn_rig *rig, const tn_rig_channel *c,
                                    int traj_index, int device, int channel) {
  const tn_rig_joint *rj = &rig->joints[c->joint];
  return (tn_stream_joint){
      .name = rj->name,
      .lim = {rj->min_rad, rj->max_rad, rj->vel_rad_s, rj->acc_rad_s2},
      .rest_rad = rj->rest_rad,
      .park_rad = c->park_rad,
      .track_rad = rj->track_rad,
      .traj_index = traj_index,
      .device = device,
      .channel = channel};
}

static tn_stream_stop stop_of(tn_rig_stop s) {
  switch (s) {
  case TN_RIG_STOP_HOLD:
    return TN_STREAM_STOP_HOLD;
  case TN_RIG_STOP_RELAX:
    return TN_STREAM_STOP_RELAX;
  case TN_RIG_STOP_RAMP_TO_REST:
    return TN_STREAM_STOP_RAMP_TO_REST;
  }
  return TN_STREAM_STOP_RAMP_TO_REST;
}

static tn_stream_fault_policy fault_of(tn_rig_fault f) {
  switch (f) {
  case TN_RIG_FAULT_DISABLE:
    return TN_STREAM_FAULT_DISABLE;
  case TN_RIG_FAULT_IGNORE:
    return TN_STREAM_FAULT_IGNORE;
  case TN_RIG_FAULT_STOP:
    return TN_STREAM_FAULT_STOP;
  }
  return TN_STREAM_FAULT_STOP;
}

void tn_cli_stream_safety(const tn_rig *rig, long watchdog_ms,
                          tn_stream_safety *sf) {
  const tn_rig_safety *rs = &rig->safety;
  sf->soft_start_s = rs->soft_start_s;
  sf->stop = stop_of(rs->stop);
  sf->watchdog_ms = watchdog_ms >= 0 ? (int)watchdog_ms : rs->watchdog_ms;
  sf->on_fault = fault_of(rs->on_fault);
  sf->max_errors = rs->max_errors > 0 ? rs->max_errors : 3;
  sf->error_rate = rs->error_rate;
  sf->error_window_s = rs->error_window_s;
  sf->tracking_rad = rs->tracking_rad;
  sf->tracking_s = rs->tracking_s;
  sf->park_s = rs->park_s;
}
