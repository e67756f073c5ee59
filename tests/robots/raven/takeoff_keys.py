"""Summary keys every take-off run reports (shared by the planar and 3D take-off tests)."""

TAKEOFF_SUMMARY_KEYS = {
    "scenario",
    "controller",
    "took_off",
    "takeoff_time_s",
    "takeoff_velocity_mps",
    "takeoff_speed_mps",
    "takeoff_pitch_deg",
    "takeoff_pitch_rate_radps",
    "takeoff_height_m",
    "max_joint_speed_degps",
    "max_abs_torque_Nm",
    "torque_limit_excess_Nm",
    "min_normal_force_N",
    "max_friction_ratio",
    "energy_out_J",
    "energy_in_J",
    "efficiency",
    "events",
    "control_step_us",
}
