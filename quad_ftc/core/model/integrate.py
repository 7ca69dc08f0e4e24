"""The one fixed-step integrator of the plants: the classical fourth-order Runge-Kutta step.

    k1 = f(t, x),  k2 = f(t + dt/2, x + dt/2 k1),  k3 = f(t + dt/2, x + dt/2 k2),
    k4 = f(t + dt, x + dt k3)
    x <- x + dt/6 (k1 + 2 k2 + 2 k3 + k4)

Its local error is O(dt^5) and its global error O(dt^4): halving dt divides the error of a
smooth solution by 16 (a unit test checks it on x' = -x and on the harmonic oscillator).
Both plants (eq. 1, ``dynamics``; the rigid body, ``rigid_body``) step with it.
"""

from quad_ftc.core.jit import jit


def rk4_step(derivative):
    """Return a compiled RK4 step for dx/dt = ``derivative(x, inputs, stage, out)``.

    ``derivative`` (a compiled function) writes dx/dt at ``x`` into ``out``; ``inputs`` is
    whatever it takes besides the state (a tuple: the wrench, the residual rotor speed and
    the plant constants); ``stage`` says where in the step the call is: 0 at its start (k1),
    1 at its middle (k2, k3), 2 at its end (k4). A derivative whose inputs are held over the
    step ignores it; one whose inputs move within the step (rotor speeds with dynamics,
    core/model/rotors.py) reads its inputs of that instant. The step is
    ``step(x, dt_s, inputs, scratch)``: it advances ``x`` (1-D float64) in place by ``dt_s``
    and works in ``scratch`` (5 x len(x) floats: k1..k4 and the trial state), so a loop of
    steps allocates nothing.

    One factory, one compiled step per derivative (numba specialises a closure on the
    function it names; it cannot cache a function that takes another as an argument). The
    plants' derivatives are ``jit(inline=True)``: each of the four calls a step passed the
    state, its output and the inputs tuple (with the constants record), and a world's
    derivative picked its stage's wrench by a run-time index; inlined, the stage is a
    constant (a world tick 1.57 -> 1.51 us, an ideal one 0.98 -> 0.96, alternated).
    """
    def step(x, dt_s, inputs, scratch):
        k1 = scratch[0]
        k2 = scratch[1]
        k3 = scratch[2]
        k4 = scratch[3]
        trial = scratch[4]   # the state where k2..k4 are evaluated
        n = x.shape[0]
        half = 0.5 * dt_s
        sixth = dt_s / 6.0
        derivative(x, inputs, 0, k1)
        for j in range(n):
            trial[j] = x[j] + half * k1[j]
        derivative(trial, inputs, 1, k2)
        for j in range(n):
            trial[j] = x[j] + half * k2[j]
        derivative(trial, inputs, 1, k3)
        for j in range(n):
            trial[j] = x[j] + dt_s * k3[j]
        derivative(trial, inputs, 2, k4)
        for j in range(n):
            x[j] += sixth * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])

    step.__name__ = step.__qualname__ = f'rk4_step_of_{derivative.__name__}'
    return jit(step)


def euler_step(derivative):
    """Return a compiled forward-Euler step for dx/dt = ``derivative(x, inputs, stage, out)``.

    ``rk4_step``'s interface (``step(x, dt_s, inputs, scratch)``, ``scratch`` the same 5 x
    len(x) floats), one derivative evaluation a step at the step's start (stage 0): first
    order, where RK4 is fourth. The flight file's ``integrator: euler`` flies it (the
    trade crazyflow's default makes: four times fewer evaluations a step).
    """
    def step(x, dt_s, inputs, scratch):
        k1 = scratch[0]
        derivative(x, inputs, 0, k1)
        for j in range(x.shape[0]):
            x[j] += dt_s * k1[j]

    step.__name__ = step.__qualname__ = f'euler_step_of_{derivative.__name__}'
    return jit(step)
