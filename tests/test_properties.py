"""Property-based hardening (hypothesis): configs, randomization ranges, actions, wire messages."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import irmarl
from irmarl.games.config import ConfigError, SnowdriftConfig, StagHuntConfig
from irmarl.physics.randomize import RandomizationConfig

# No example database: nothing is written into the work tree; CI runs are reproducible by seed.
FAST = settings(max_examples=40, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
MANY = settings(FAST, max_examples=120)  # sampled_from over every invalid case: cover them all
SLOW = settings(FAST, max_examples=2)


@st.composite
def world_fields(draw, max_side=9, max_robots=6):
    height, width = draw(st.integers(2, max_side)), draw(st.integers(2, max_side))
    robots = draw(st.integers(1, min(max_robots, height * width - 1)))
    substeps = draw(st.integers(1, 20))
    timestep = draw(st.sampled_from([0.002, 0.005, 0.01]))
    period = draw(st.floats(timestep * substeps, 3.0, allow_nan=False))
    return dict(num_robots=robots, height=height, width=width, max_steps=draw(st.integers(1, 60)),
                observe_reputations=draw(st.booleans()), observation=draw(st.sampled_from(["global", "local"])),
                view_radius=draw(st.integers(1, 4)), physics_timestep=timestep, control_substeps=substeps,
                control_period=period)


@st.composite
def snowdrift_configs(draw, **kw):
    fields = draw(world_fields(**kw))
    free = fields["height"] * fields["width"] - fields["num_robots"]
    return SnowdriftConfig(**fields, num_piles=draw(st.integers(1, free)),
                           benefit=draw(st.floats(0, 20)), cost=draw(st.floats(0, 20)))


@st.composite
def staghunt_configs(draw, **kw):
    fields = draw(world_fields(**kw))
    free = fields["height"] * fields["width"] - fields["num_robots"]
    hares = draw(st.integers(0, free))
    stags = draw(st.integers(0 if hares else 1, free - hares))
    hunters = draw(st.integers(1, fields["num_robots"]))
    # reach 0 needs a lone hunter: robots never share a cell (the config refuses the other case)
    reach = draw(st.integers(0 if hunters == 1 else 1, 2))
    return StagHuntConfig(**fields, num_hares=hares, num_stags=stags, stag_min_hunters=hunters, stag_reach=reach)


def _step_through(env, actions: np.ndarray) -> None:
    obs, _ = env.reset(seed=0)
    space = env.observation_space(env.possible_agents[0])
    for acts in actions:
        if not env.agents:
            obs, _ = env.reset()
        obs, rew, term, trunc, infos = env.step({a: int(acts[i]) for i, a in enumerate(env.possible_agents)})
        for a, o in obs.items():
            assert o.shape == space.shape and np.all(np.abs(o) <= 1.0) and np.isfinite(rew[a])


@FAST
@given(config=st.one_of(snowdrift_configs(), staghunt_configs()), data=st.data())
def test_every_valid_config_builds_and_steps_on_the_grid(config, data):
    game = "snowdrift" if isinstance(config, SnowdriftConfig) else "staghunt"
    env = irmarl.make_env(game, **dataclasses.asdict(config))
    actions = data.draw(st.lists(st.lists(st.integers(0, 4), min_size=config.num_robots,
                                          max_size=config.num_robots), min_size=1, max_size=8))
    _step_through(env, np.array(actions))


@SLOW
@given(config=snowdrift_configs(max_side=4, max_robots=3), seed=st.integers(0, 2**16))
def test_valid_configs_build_and_step_on_physics(config, seed):
    config = config.replace(control_period=max(0.25, config.physics_timestep * config.control_substeps))
    env = irmarl.make_env("snowdrift", backend="physics", randomization=RandomizationConfig(),
                          **dataclasses.asdict(config))
    _step_through(env, np.random.default_rng(seed).integers(0, 5, (2, config.num_robots)))


# field -> values it must refuse
INVALID = {
    "num_robots": [0, -3, 2.0, True, "4", 5000], "height": [1, 0, 3.5, None], "width": [1, "8", 2000],
    "max_steps": [0, -1, 1.5], "observe_reputations": [1, "yes", None], "observation": ["egocentric", 3, None],
    "view_radius": [0, 33, 1.0], "physics_timestep": [0.0, -0.001, 0.1, float("nan"), "0.005"],
    "control_substeps": [0, 1001, 2.5], "control_period": [0.0, 61.0, float("inf"), 0.01],
    "num_piles": [0, -1, 4097, 1.5, 100], "benefit": [-1.0, float("nan"), 1e7, "6"], "cost": [-0.5, None],
}
INVALID_SSH = {"num_hares": [-1, 1.0], "stag_min_hunters": [0, 5, 1.5], "stag_reach": [-1, 3],
               "hare_reward": [-1.0, float("inf")], "stag_reward": ["10"]}


@MANY
@given(case=st.sampled_from([(f, v) for f, vs in INVALID.items() for v in vs]))
def test_invalid_snowdrift_fields_are_refused_by_name(case):
    field, value = case
    with pytest.raises(ConfigError) as err:
        SnowdriftConfig(**{field: value})
    assert err.value.field == field, str(err.value)
    with pytest.raises(ConfigError) as err:
        irmarl.make_env("ssg", **{field: value})
    assert err.value.field == field


@MANY
@given(case=st.sampled_from([(f, v) for f, vs in INVALID_SSH.items() for v in vs]))
def test_invalid_staghunt_fields_are_refused_by_name(case):
    field, value = case
    with pytest.raises(ConfigError) as err:
        StagHuntConfig(**{field: value})
    assert err.value.field == field, str(err.value)


@FAST
@given(name=st.text(min_size=1, max_size=12).filter(lambda s: s not in {f.name for f in
                                                                        dataclasses.fields(SnowdriftConfig)}))
def test_unknown_fields_are_refused_by_name(name):
    with pytest.raises(ConfigError) as err:
        irmarl.make_config("ssg", **{name: 1})
    assert err.value.field == name


SPREADS = ["friction", "mass", "inertia", "wheel_radius", "wheel_separation", "motor_gain", "velocity_limit"]


@FAST
@given(fields=st.fixed_dictionaries({name: st.floats(0.0, 0.2) for name in SPREADS}),
       latency=st.tuples(st.integers(0, 30), st.integers(0, 30)), noise=st.floats(0.0, 0.01), seed=st.integers(0, 99))
def test_valid_randomization_ranges_build_and_sample_inside(fields, latency, noise, seed):
    from irmarl.physics.randomize import ModelRandomizer

    lo, hi = sorted(latency)
    rc = RandomizationConfig(**fields, latency_min=lo, latency_max=hi, pose_noise_xy=noise, pose_noise_yaw=noise)
    rand: ModelRandomizer = _small_world()._randomizer
    p = rand.sample(rc, np.random.default_rng(seed))
    assert np.all((p.latency >= lo) & (p.latency <= hi))
    assert np.all(np.abs(p.wheel_radius / rand.nominal_radius - 1) <= rc.wheel_radius + 1e-9)
    assert abs(p.friction - 1) <= rc.friction + 1e-9
    for drawn, nominal, spread in [(p.mass_scale, 1.0, rc.mass), (p.inertia_scale, 1.0, rc.inertia),
                                   (p.wheel_separation, rand.nominal_separation, rc.wheel_separation),
                                   (p.motor_gain, rand.nominal_gain, rc.motor_gain),
                                   (p.velocity_limit, rand.nominal_limit, rc.velocity_limit)]:
        assert np.all(np.abs(drawn / nominal - 1) <= spread + 1e-9)


_WORLD = []


def _small_world():
    if not _WORLD:
        from irmarl.physics.world import PhysicsWorld

        _WORLD.append(PhysicsWorld(SnowdriftConfig(num_robots=1, num_piles=1, height=2, width=2), ["pile"],
                                   RandomizationConfig()))
    return _WORLD[0]


@FAST
@given(field=st.sampled_from(SPREADS + ["pose_noise_xy", "pose_noise_yaw", "latency_min", "latency_max"]),
       value=st.one_of(st.floats(-10, -1e-6), st.floats(1.0, 1e4), st.just(float("nan")), st.text(max_size=3),
                       st.none(), st.booleans()))
def test_invalid_randomization_ranges_are_refused_by_name(field, value):
    if field.startswith("latency") and isinstance(value, float) and value >= 1.0:
        value = value + 0.5  # a non-integer latency (integers up to 1000 substeps are valid)
    with pytest.raises(ConfigError) as err:
        RandomizationConfig(**{field: value})
    assert err.value.field == field


BAD_ACTIONS = st.one_of(st.integers(5, 10**6), st.integers(-10**6, -1), st.floats(0.1, 3.9).filter(
    lambda x: x != int(x)), st.text(max_size=4), st.none(), st.just(float("nan")))


@FAST
@given(good=st.lists(st.integers(0, 4), min_size=4, max_size=4), bad=BAD_ACTIONS, slot=st.integers(0, 3))
def test_out_of_range_or_wrongly_typed_actions_get_a_clear_error(good, bad, slot):
    env = _grid_env()
    env.reset(seed=0)
    actions = {a: good[i] for i, a in enumerate(env.possible_agents)}
    actions[env.possible_agents[slot]] = bad
    with pytest.raises(ValueError, match="actions"):
        env.step(actions)
    env.step({a: good[i] for i, a in enumerate(env.possible_agents)})  # the env is still usable


_ENV = []


def _grid_env():
    if not _ENV:
        _ENV.append(irmarl.make_env("ssg", max_steps=10_000))
    return _ENV[0]


@FAST
@given(datagram=st.one_of(st.binary(max_size=200), st.dictionaries(
    st.sampled_from(["v", "type", "robot", "seq", "stamp", "x", "y", "theta", "linear", "angular"]),
    st.one_of(st.integers(-3, 3), st.floats(allow_nan=True), st.text(max_size=5), st.none(),
              st.sampled_from(["pose", "twist", "hello", "stop"]),
              st.fixed_dictionaries({"x": st.floats(), "y": st.floats(), "z": st.floats()})),
    max_size=10).map(lambda d: __import__("json").dumps(d).encode())))
def test_any_datagram_decodes_or_is_refused_cleanly(datagram):
    from irmarl.deploy.messages import MessageError, decode

    try:
        message = decode(datagram)
    except MessageError:
        return
    assert decode(message.encode()) == message  # whatever is accepted round-trips
