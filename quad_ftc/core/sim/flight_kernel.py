"""One compiled flight: the runner's whole tick loop in one numba call.

The offline ClosedLoop (core/sim/runner.py) calls the compiled per-tick functions from Python,
about 10 us a tick, most of it Python calling small kernels. ``fly`` runs the same tick
order (the runner's docstring) inside one compiled function that calls the very same
per-tick functions (frames, position_step, smc_step, allocate, schedule_effectiveness,
end_code, advance_with), so its log is bit-identical to ClosedLoop's (tests on cases 1-4
and on generated cases) at well under a microsecond a tick. Campaigns and ``quad-ftc sim``
fly through it; the graph nodes keep calling the per-tick functions one at a time.

Covered: the paper's plant (eq. 1) with NASMC or MASMC and the PID position loop, any
case, flight and vehicle file. Anything else flies through ClosedLoop (``supports``).
"""

import numpy as np
from quad_ftc.core.control.attitude import known_model_terms, smc_step
from quad_ftc.core.control.position import position_step
from quad_ftc.core.jit import jit, JIT_ENABLED
from quad_ftc.core.model.dynamics import advance_with, allocate, plant_constants
from quad_ftc.core.model.faults import schedule_effectiveness
from quad_ftc.core.model.frames import (euler_to_quaternion, odometry_to_state,
                                        quaternion_to_euler, state_to_odometry)
from quad_ftc.core.sim.build import (make_attitude_controller, make_plant,
                                     make_position_controller, tick_count)
from quad_ftc.core.sim.flight_log import ROW_FLOATS, table_to_log
from quad_ftc.core.sim.reference import filter_sample, RollProfileReference
from quad_ftc.core.sim.scenario import check_run_length
from quad_ftc.core.sim.termination import end_code, FLYING
from quad_ftc.core.timing import NS_PER_S, period_ns


@jit
def _extrapolate(stamp_s, angles, rates, accels, t_s):
    """AttitudeSetpoint.at, the same arithmetic (a test checks the two agree to the bit)."""
    dt = t_s - stamp_s
    half_dt = 0.5 * dt
    return ((angles[0] + dt * (rates[0] + half_dt * accels[0]),
             angles[1] + dt * (rates[1] + half_dt * accels[1]),
             angles[2] + dt * (rates[2] + half_dt * accels[2])),
            (rates[0] + dt * accels[0], rates[1] + dt * accels[1], rates[2] + dt * accels[2]))


@jit
def _reference(t_s, has_roll, position_m, filt_initial, filt_t, filt_size, filt_n, consts):
    """Sample the case's reference (RollProfileReference or WaypointReference) at ``t_s``.

    Returns (position, velocity, acceleration, roll (angle, rate, acceleration)).
    """
    wn2, decay, wd = consts[0], consts[1], consts[2]
    if has_roll:
        roll = filter_sample(t_s, filt_initial[3], filt_t[3, :filt_n[3]],
                             filt_size[3, :filt_n[3]], wn2, decay, wd)
        return ((position_m[0], position_m[1], position_m[2]), (0.0, 0.0, 0.0),
                (0.0, 0.0, 0.0), roll)
    x, vx, ax = filter_sample(t_s, filt_initial[0], filt_t[0, :filt_n[0]],
                              filt_size[0, :filt_n[0]], wn2, decay, wd)
    y, vy, ay = filter_sample(t_s, filt_initial[1], filt_t[1, :filt_n[1]],
                              filt_size[1, :filt_n[1]], wn2, decay, wd)
    z, vz, az = filter_sample(t_s, filt_initial[2], filt_t[2, :filt_n[2]],
                              filt_size[2, :filt_n[2]], wn2, decay, wd)
    return (x, y, z), (vx, vy, vz), (ax, ay, az), (0.0, 0.0, 0.0)


@jit
def fly_kernel(log, n_ticks, tick_period_ns, position_every, substeps, dt_physics_s, state,
               plant_p, law_inertia, rotor_inertia, thrust_coefficient, drag_coefficient,
               arm_length_m, rotor_thrust_max_n, hover_force_n, gains, rbf, dt_attitude_s,
               gamma_hat, weights, kp, kd, ki, dt_position_s, mass_kg, gravity_m_s2,
               regulate_xy, has_roll, position_m, filt_initial, filt_t, filt_size, filt_n,
               filt_consts, fault_rotor, fault_loss, fault_onset, fault_ramp, fault_end):
    """Fly every tick into ``log`` (ROW_FLOATS x n_ticks); return (ticks written, end code).

    ``state`` (the plant), ``gamma_hat`` and ``weights`` (the law) advance in place.
    """
    scratch = np.empty((5, 12))
    telemetry = np.zeros(9)
    surface = telemetry[0:3]
    fault_estimate = telemetry[6:9]
    gamma_view = telemetry[3:6]
    torques = np.zeros(3)
    integral = np.zeros(3)
    forces = (hover_force_n, hover_force_n, hover_force_n, hover_force_n)
    sp_stamp = 0.0
    sp_angles = (0.0, 0.0, 0.0)
    sp_rates = (0.0, 0.0, 0.0)
    sp_accels = (0.0, 0.0, 0.0)
    sp_thrust = 0.0
    ref_position = (0.0, 0.0, 0.0)
    for k in range(n_ticks):
        t_s = (k * tick_period_ns) / NS_PER_S                          # timing.stamp_to_s
        x = odometry_to_state(state_to_odometry(state))                # 1. sample
        if k % position_every == 0:                                    # 2. position loop
            ref_position, ref_velocity, ref_accel, roll_ref = _reference(
                t_s, has_roll, position_m, filt_initial, filt_t, filt_size, filt_n,
                filt_consts)
            roll_d, pitch_d, yaw_d, roll_rate_d, roll_acc_d, sp_thrust = position_step(
                (x[0], x[1], x[2]), (x[6], x[7], x[8]), x[5], ref_position, ref_velocity,
                ref_accel, 0.0, has_roll, roll_ref, kp, kd, ki, integral, dt_position_s,
                mass_kg, gravity_m_s2, regulate_xy)
            qx, qy, qz, qw = euler_to_quaternion(roll_d, pitch_d, yaw_d)
            sp_angles = quaternion_to_euler(qx, qy, qz, qw)            # the message's round trip
            sp_stamp = t_s
            sp_rates = (roll_rate_d, 0.0, 0.0)
            sp_accels = (roll_acc_d, 0.0, 0.0)
        angles_d, rates_d = _extrapolate(sp_stamp, sp_angles, sp_rates, sp_accels, t_s)
        rates = (x[9], x[10], x[11])                                   # 3. attitude law
        known = known_model_terms(rates, forces, law_inertia, rotor_inertia,
                                  thrust_coefficient, rotor_thrust_max_n)
        smc_step((x[3], x[4], x[5]), rates, angles_d, rates_d, sp_accels, known, gains, rbf,
                 dt_attitude_s, gamma_hat, weights, surface, fault_estimate, torques)
        forces = allocate(sp_thrust, torques[0], torques[1], torques[2], arm_length_m,
                          thrust_coefficient, drag_coefficient)
        eff = schedule_effectiveness(t_s, fault_rotor, fault_loss, fault_onset,   # 4. faults
                                     fault_ramp, fault_end)
        gamma_view[:] = gamma_hat
        log[0, k] = t_s                 # column-major: each column is one array of the log
        for j in range(12):
            log[1 + j, k] = x[j]
        for j in range(3):
            log[13 + j, k] = ref_position[j]
            log[16 + j, k] = angles_d[j]
        for j in range(4):
            log[19 + j, k] = forces[j]
            log[23 + j, k] = eff[j]
        for j in range(9):
            log[27 + j, k] = telemetry[j]
        code = end_code(state, forces, x)
        if code != FLYING:
            return k + 1, code
        advance_with(state, forces, eff, dt_physics_s, substeps, plant_p, scratch)  # 5.
    return n_ticks, FLYING


def supports(controller, flight=None):
    """Tell whether ``fly`` covers this flight (else ClosedLoop flies it)."""
    return JIT_ENABLED and controller.law in ('nasmc', 'masmc') and \
        getattr(flight, 'plant_model', 'paper') == 'paper'


def _filters(reference):
    """Pack the reference's eq. 34 filters as (initial[4], t[4, J], size[4, J], n[4], consts)."""
    if isinstance(reference, RollProfileReference):
        filters = [None, None, None, reference.roll]
        position = tuple(float(v) for v in reference.position_m)
    else:
        filters = list(reference.axes) + [None]
        position = (0.0, 0.0, 0.0)
    jumps = max([len(f.jump_t_s) for f in filters if f is not None] + [1])
    initial = np.zeros(4)
    t = np.zeros((4, jumps))
    size = np.zeros((4, jumps))
    n = np.zeros(4, dtype=np.int64)
    consts = np.zeros(3)
    for i, f in enumerate(filters):
        if f is None:
            continue
        initial[i] = f.initial
        n[i] = len(f.jump_t_s)
        t[i, :n[i]] = f.jump_t_s
        size[i, :n[i]] = f.jump_size
        consts[:] = f.constants
    return position, initial, t, size, n, consts


def fly(case, controller, flight, vehicle):
    """Fly ``case`` in one compiled call; return (FlightLog, end code).

    The plant, law and position loop are built by the runner's own constructors, so their
    initial state is ClosedLoop's.
    """
    check_run_length(case, flight)
    plant = make_plant(case, vehicle, flight)
    attitude = make_attitude_controller(controller, vehicle, flight)
    position = make_position_controller(case, vehicle, flight)
    law = attitude.law
    n_ticks = tick_count(case, flight)
    table = np.empty((ROW_FLOATS, n_ticks))
    ref_position, initial, filt_t, filt_size, filt_n, consts = _filters(case.reference)
    rotor, loss, onset, ramp, end = case.faults.arrays
    nominal = attitude.vehicle
    written, code = fly_kernel(
        table, n_ticks, period_ns(flight.attitude_rate_hz), flight.position_every,
        flight.physics_substeps, plant.dt_s, plant.state, plant_constants(plant.vehicle),
        law.inertia_kg_m2, nominal.rotor_inertia_kg_m2, nominal.thrust_coefficient_n_s2,
        nominal.drag_torque_coefficient_n_m_s2, nominal.arm_length_m,
        nominal.rotor_thrust_max_n, attitude.forces_n[0],
        law._gains, law._rbf, law.dt_s, law.gamma_hat, law.weights, position.gains.kp,
        position.gains.kd, position.gains.ki, position.dt_s, position.mass_kg,
        position.gravity_m_s2, position.regulate_xy,
        isinstance(case.reference, RollProfileReference),
        ref_position, initial, filt_t, filt_size, filt_n, consts, rotor, loss, onset, ramp,
        end)
    return table_to_log(table[:, :written], case.reference.regulates_xy, column_major=True), code
