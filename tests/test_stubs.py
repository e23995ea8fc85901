"""The hand-written stubs (swarm_env/_core.pyi) agree with the native module.

mypy trusts the stubs blindly, so they are checked here against the module as built:

* the same public names (functions, classes, ``__version__``) both ways, and per class the
  same methods and properties (a stub ``@property`` is a native getter);
* every signature: parameter names, kinds and defaults as the native text signature has them;
* every return annotation, by value: each function, method and property is called on a real
  env / batch / expert / shield and its result checked against the stub's annotation
  (element types of lists, tuples and dicts, numpy dtypes), so a binding that changes what it
  returns breaks this test instead of silently breaking the users' type checks.
"""

from __future__ import annotations

import ast
import inspect
import json
import types
import typing
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from swarm_env import _core
from swarm_env.config import ScenarioConfig
from swarm_env.expert import expert_config

STUB = Path(__file__).resolve().parents[1] / "swarm_env" / "_core.pyi"
TREE = ast.parse(STUB.read_text())


def _stub_namespace() -> dict[str, Any]:
    """The stub executed as a module (annotations postponed), for ``typing.get_type_hints``."""
    ns: dict[str, Any] = {"__name__": "_core_stub"}
    exec(compile("from __future__ import annotations\n" + STUB.read_text(), str(STUB), "exec"), ns)
    return ns


NS = _stub_namespace()
STUB_FUNCS = {n.name: n for n in TREE.body if isinstance(n, ast.FunctionDef)}
STUB_CLASSES = {n.name: n for n in TREE.body if isinstance(n, ast.ClassDef)}
STUB_VARS = {n.target.id for n in TREE.body if isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name)}


def _is_property(fn: ast.FunctionDef) -> bool:
    return any(isinstance(d, ast.Name) and d.id == "property" for d in fn.decorator_list)


def _members(cls: ast.ClassDef) -> dict[str, ast.FunctionDef]:
    """The class's defs by name; a property's setter (a second def of the name) is not a member."""
    out: dict[str, ast.FunctionDef] = {}
    for m in cls.body:
        if isinstance(m, ast.FunctionDef):
            out.setdefault(m.name, m)
    return out


def test_module_names_match_both_ways():
    public = {n for n in dir(_core) if not n.startswith("_")} | {"__version__"}
    assert set(STUB_FUNCS) | set(STUB_CLASSES) | STUB_VARS == public
    assert isinstance(_core.__version__, str)


@pytest.mark.parametrize("name", sorted(STUB_CLASSES))
def test_class_members_match_both_ways(name):
    native = getattr(_core, name)
    stub = _members(STUB_CLASSES[name])
    own = {m for m in vars(native) if m not in {"__doc__", "__module__", "__new__", "__dict__", "__weakref__"}}
    assert set(stub) - {"__init__"} == own, (name, set(stub) - {"__init__"} ^ own)
    for m, fn in stub.items():
        if m == "__init__":
            continue
        is_getter = inspect.isdatadescriptor(inspect.getattr_static(native, m))
        assert _is_property(fn) == is_getter, f"{name}.{m}: stub property={_is_property(fn)}, native getter={is_getter}"


def _stub_params(fn: ast.FunctionDef, method: bool) -> list[tuple[str, object]]:
    args = fn.args
    assert not args.vararg and not args.kwarg and not args.kwonlyargs, fn.name
    names = [a.arg for a in args.posonlyargs + args.args]
    defaults = [ast.literal_eval(d) for d in args.defaults]
    values: list[object] = [inspect.Parameter.empty] * (len(names) - len(defaults)) + defaults
    pairs = list(zip(names, values))
    return pairs[1:] if method else pairs


def _native_params(obj: Any, method: bool) -> list[tuple[str, object]]:
    params = list(inspect.signature(obj).parameters.values())
    if method:
        assert params[0].name == "self"
        params = params[1:]
    for p in params:
        assert p.kind is inspect.Parameter.POSITIONAL_OR_KEYWORD, (obj, p)
    return [(p.name, p.default) for p in params]


def _signatures() -> list[tuple[str, Any, ast.FunctionDef, bool]]:
    out = [(n, getattr(_core, n), fn, False) for n, fn in STUB_FUNCS.items()]
    for cname, cls in STUB_CLASSES.items():
        native = getattr(_core, cname)
        for m, fn in _members(cls).items():
            if _is_property(fn):
                continue
            out.append((f"{cname}.{m}", native if m == "__init__" else getattr(native, m), fn, m != "__init__"))
    return out


@pytest.mark.parametrize(
    ("name", "native", "stub", "method"), _signatures(), ids=lambda v: v if isinstance(v, str) else ""
)
def test_signatures_match(name, native, stub, method):
    if stub.name == "__init__":  # the constructor's text signature is the class's
        assert _stub_params(stub, True) == _native_params(native, False), name
    else:
        assert _stub_params(stub, method) == _native_params(native, method), name


# -- return values against the annotations ------------------------------------------------


def conforms(value: Any, tp: Any) -> bool:
    """Does ``value`` have type ``tp`` (the subset of typing the stub uses)? Strict about
    bool (not an int here) and about numpy dtypes; int is accepted for float (PEP 484)."""
    if tp is Any or tp is object:
        return True
    if tp is None or tp is type(None):
        return value is None
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (types.UnionType, typing.Union):
        return any(conforms(value, a) for a in args)
    if tp is bool:
        return isinstance(value, bool)
    if tp is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if tp is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if origin is np.ndarray:
        if not isinstance(value, np.ndarray):
            return False
        dtype_arg = typing.get_args(args[1])[0] if len(args) == 2 else Any
        return dtype_arg is Any or value.dtype.type is dtype_arg
    if origin is list:
        return isinstance(value, list) and all(conforms(v, args[0]) for v in value)
    if origin is dict:
        return isinstance(value, dict) and all(conforms(k, args[0]) and conforms(v, args[1]) for k, v in value.items())
    if origin is tuple:
        if not isinstance(value, tuple):
            return False
        if len(args) == 2 and args[1] is Ellipsis:
            return all(conforms(v, args[0]) for v in value)
        return len(value) == len(args) and all(conforms(v, a) for v, a in zip(value, args))
    if isinstance(tp, type):
        if tp.__name__ in STUB_CLASSES:  # a stub class stands for the native one
            return isinstance(value, getattr(_core, tp.__name__))
        return isinstance(value, tp)
    raise AssertionError(f"conforms(): unsupported annotation {tp!r}")


def _return_type(qualname: str) -> Any:
    if "." not in qualname:
        return typing.get_type_hints(NS[qualname], NS)["return"]
    cname, m = qualname.split(".")
    attr = inspect.getattr_static(NS[cname], m)
    fn = attr.fget if isinstance(attr, property) else attr
    return typing.get_type_hints(fn, NS)["return"]


def _observed() -> dict[str, Any]:
    """One real result of every stubbed function, method and property."""
    out: dict[str, Any] = {}
    paper = ScenarioConfig.paper().to_json()
    random = ScenarioConfig.random().to_json()
    adaptive = expert_config("pso-mpc").to_json()
    shield_json = _core.shield_default_config_json()
    short = json.dumps({**json.loads(paper), "episode_steps": 40})

    out["validate_config"] = _core.validate_config(paper)
    out["preset_config_json"] = _core.preset_config_json("paper")
    out["validate_expert_config"] = _core.validate_expert_config(adaptive)
    out["expert_preset_json"] = _core.expert_preset_json("adaptive")
    out["evaluate_expert"] = _core.evaluate_expert(short, adaptive, [0, 1])
    out["bench_mpc_backends"] = _core.bench_mpc_backends(short, adaptive, [0], 1)
    out["record_mpc_problems"] = _core.record_mpc_problems(short, adaptive, [0])
    out["validate_shield_config"] = _core.validate_shield_config(shield_json)
    out["shield_default_config_json"] = shield_json
    out["quadrotor_preset_json"] = qp = _core.quadrotor_preset_json("px4_sih_quadx")
    s0 = np.r_[0.0, 0.0, 10.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 700.0, 700.0, 700.0, 700.0]
    out["quadrotor_rollout"] = _core.quadrotor_rollout(qp, 0.005, s0, np.full((3, 4), 700.0))

    env = _core.CoreEnv(short, 3)
    for p in ("n_drones", "obs_dim", "action_dim", "state_dim", "step_index", "done", "started", "episode_seed"):
        out[f"CoreEnv.{p}"] = getattr(env, p)
    out["CoreEnv.config_json"] = env.config_json()
    out["CoreEnv.pair_search"] = [env.pair_search]
    out["CoreEnv.set_pair_search"] = env.set_pair_search("all_pairs")
    out["CoreEnv.pair_search"].append(env.pair_search)
    env.set_pair_search("grid")
    out["CoreEnv.reset"] = env.reset(3)
    n = env.n_drones
    out["CoreEnv.step"] = env.step(np.zeros((n, 3), np.float32))
    out["CoreEnv.observations"] = env.observations()
    out["CoreEnv.alive"] = env.alive()
    out["CoreEnv.state"] = env.state()
    out["CoreEnv.drone_states"] = env.drone_states()
    out["CoreEnv.obstacle_states"] = env.obstacle_states()
    field = _core.CoreEnv(json.dumps({**json.loads(_core.preset_config_json("field")), "episode_steps": 40}), 5)
    field.reset(5)
    for _ in range(5):
        field.step(np.zeros((field.n_drones, 3), np.float32))
    out["CoreEnv.tracks"] = field.tracks()
    out["CoreEnv.scan"] = field.scan()
    out["CoreEnv.render"] = env.render(64, 32)
    out["CoreEnv.__getnewargs__"] = env.__getnewargs__()
    out["CoreEnv.__getstate__"] = state = env.__getstate__()
    out["CoreEnv.__setstate__"] = env.__setstate__(state)

    expert = _core.Expert(adaptive, env)
    out["Expert.config_json"] = expert.config_json()
    out["Expert.act"] = expert.act(env)
    out["Expert._force_mpc_failure"] = expert._force_mpc_failure(False)
    out["CoreEnv.metrics"] = env.metrics()  # mid-episode: some figures still absent (None)
    out["Expert.run_episode"] = expert.run_episode(env, True)
    out["CoreEnv.metrics"] = [out["CoreEnv.metrics"], env.metrics()]
    other = _core.CoreEnv(short, 4)
    other.reset(4)
    out["Expert.run_episode"] = [out["Expert.run_episode"], _core.Expert(adaptive, other).run_episode(other)]

    shield = _core.Shield(shield_json, env)
    env.reset(5)
    out["Shield.config_json"] = shield.config_json()
    out["Shield.filter"] = shield.filter(env, np.zeros((n, 3), np.float32))
    out["Shield.stats"] = shield.stats()
    out["Shield.reset_stats"] = shield.reset_stats()

    batch = _core.BatchEnv(random, [0, 1])
    for p in ("num_worlds", "n_drones", "obs_dim", "action_dim", "rows", "state_dim"):
        out[f"BatchEnv.{p}"] = getattr(batch, p)
    out["BatchEnv.set_parallel"] = batch.set_parallel(False)
    out["BatchEnv.reset"] = batch.reset([0, 1])
    rows, d = batch.rows, batch.obs_dim
    out["BatchEnv.observations"] = batch.observations()
    out["BatchEnv.end_rule"] = batch.end_rule
    out["BatchEnv.reset_worlds"] = batch.reset_worlds([1])
    out["BatchEnv.observations_of"] = batch.observations_of([1, 0])
    out["BatchEnv.states_of"] = batch.states_of([0])
    bexpert = _core.BatchExpert(adaptive, batch)
    out["BatchExpert.act"] = bexpert.act(batch)
    bshield = _core.BatchShield(shield_json, batch)
    out["BatchShield.config_json"] = bshield.config_json()
    out["BatchShield.set_parallel"] = bshield.set_parallel(False)
    out["BatchShield.filter"] = bshield.filter(batch, np.zeros((rows, 3), np.float32))
    out["BatchShield.stats"] = bshield.stats()
    out["BatchShield.reset_stats"] = bshield.reset_stats()
    out["BatchEnv.states"] = batch.states()
    out["BatchEnv.world_metrics"] = batch.world_metrics(0)
    out["BatchEnv.render"] = batch.render(1, 64, 32)
    # Crash every drone of world 0 (full throttle down into the ground): the world ends.
    down = np.zeros((rows, 3), np.float32)
    down[:, 2] = -1.0
    steps = []
    while True:
        steps.append(batch.step(down))
        if 0 in steps[-1][4]:
            break
        assert len(steps) < 200, "world 0 never ended"
    out["BatchEnv.step"] = steps[-1]
    buffers = (np.empty((rows, d), np.float32), np.empty(rows, np.float32), np.empty(rows, bool), np.empty(rows, bool))
    out["BatchEnv.step_into"] = batch.step_into(down, *buffers)
    out["BatchEnv.final_observations"] = batch.final_observations(0)
    out["BatchEnv.final_state"] = batch.final_state(0)
    out["BatchEnv.episode_end"] = batch.episode_end(0)
    out["BatchEnv.final_metrics"] = batch.final_metrics(0)
    out["BatchEnv.final_causes"] = batch.final_causes(0)
    return out


def _stubbed_returns() -> set[str]:
    names = set(STUB_FUNCS)
    for cname, cls in STUB_CLASSES.items():
        names |= {f"{cname}.{m}" for m in _members(cls) if m != "__init__"}
    return names


def test_every_return_value_matches_its_annotation():
    observed = _observed()
    assert set(observed) == _stubbed_returns(), "a stubbed callable has no observed value (or vice versa)"
    bad = []
    for name, value in sorted(observed.items()):
        tp = _return_type(name)
        values = value if name in ("CoreEnv.metrics", "CoreEnv.pair_search", "Expert.run_episode") else [value]
        bad += [f"{name}: {v!r:.200} is not {tp}" for v in values if not conforms(v, tp)]
    assert not bad, "\n".join(bad)


def test_the_value_checker_can_fail():
    """conforms() is what the test above relies on: it rejects what the stubs must not allow."""
    f32, f64 = np.zeros(2, np.float32), np.zeros(2)
    assert conforms(f32, _return_type("CoreEnv.state"))
    assert not conforms(f64, _return_type("CoreEnv.state"))  # dtype checked
    assert not conforms([1.0, True], list[float])  # a bool is not a float here
    assert not conforms({"a": None}, dict[str, float])
    assert not conforms((f32, [1.0]), tuple[np.ndarray, list[int]])
    assert conforms((1, 2, 3), tuple[int, ...]) and not conforms((1, "2"), tuple[int, ...])
    assert conforms(None, int | None) and not conforms("x", int | None)
