import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from robot_bridge.panda_model import load_panda
from robot_bridge.stopping import StopEnvelope, StopPlanner

PANDA = load_panda()
PLANNER = StopPlanner(PANDA)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**16), speed=st.floats(0.0, 1.0), along=st.booleans(), gain=st.floats(-20.0, 20.0),
       el=st.floats(0.0, 1.1))
def test_the_stop_envelope_holds_every_velocity_of_the_rest_of_the_stop(seed, speed, along, gain, el):
    # states as the player has them (acceleration along the velocity, possibly braking hard at low speed)
    # and arbitrary ones; sampled at 0.1 ms, the stop's velocities from el on stay in the box, which is tight
    rng = np.random.default_rng(seed)
    dq = rng.uniform(-1.0, 1.0, 7) * PANDA.v_max * speed
    ddq = dq * gain if along else rng.uniform(-1.0, 1.0, 7) * PANDA.a_max
    ddq = np.clip(ddq, -0.99 * PANDA.a_max, 0.99 * PANDA.a_max)
    traj = PLANNER.plan(PANDA.q_ready, dq, ddq)
    env = StopEnvelope(traj)
    t0 = el * traj.duration
    ts = np.arange(t0, traj.duration + 1e-4, 1e-4)
    v = np.array([traj.at_time(min(t, traj.duration))[1] for t in ts] + [np.zeros(7)])  # and at rest after it
    lo, hi = env.box(t0, traj.at_time(min(t0, traj.duration))[1])
    assert np.all(v >= lo - 1e-12) and np.all(v <= hi + 1e-12)
    # tight: each bound is reached by the stop (to the sampling: 0.1 ms of the largest deceleration)
    slack = 1e-4 * np.asarray(PANDA.a_max) + 1e-8
    assert np.all(hi - v.max(axis=0) <= slack) and np.all(v.min(axis=0) - lo <= slack)
