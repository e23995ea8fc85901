//! `swarm_env._core`: thin PyO3 bindings of `swarm-core`.
//!
//! Rules kept here: every input is validated in Rust and mapped to `ValueError` /
//! `RuntimeError` (never a panic across the FFI boundary); heavy work runs with the GIL
//! released (`Python::detach`); arrays handed to Python are fresh copies.

use nalgebra::Vector3;
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use numpy::PyReadwriteArray1;
use numpy::PyReadwriteArray2;
use swarm_core::config::QuadrotorParams;
use swarm_core::control::expert::{self, BatchExpert, Expert, ExpertConfig, Trace};
use swarm_core::control::shield::{BatchShield, SafetyShield, ShieldConfig, ShieldStats};
use swarm_core::env::batch::{BatchEnv, EndRule};
use swarm_core::env::{Status, SwarmEnv};
use swarm_core::error::{ConfigError, EnvError};
use swarm_core::world::quadrotor::{Attitude, QuadModel};
use swarm_core::ScenarioConfig;

fn config_err(e: ConfigError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn env_err(e: EnvError) -> PyErr {
    match e {
        EnvError::NeedsReset(_) => PyRuntimeError::new_err(e.to_string()),
        _ => PyValueError::new_err(e.to_string()),
    }
}

/// Converts metrics into a dict. Minimum distances with nothing to measure (serialised as
/// JSON `null`) become `float('inf')`; other absent figures (`avoidance_time_s`,
/// `response_delay_s` when there was no trigger / no response) become `None`.
fn metrics_dict<'py>(
    py: Python<'py>,
    m: &swarm_core::env::metrics::EpisodeMetrics,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let val = serde_json::to_value(m).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    if let serde_json::Value::Object(map) = val {
        for (k, v) in map {
            let inf_if_null = k.starts_with("min_");
            set_json(&d, &k, v, inf_if_null)?;
        }
    }
    Ok(d)
}

fn json_to_py<'py>(
    py: Python<'py>,
    v: serde_json::Value,
    inf_if_null: bool,
) -> PyResult<Bound<'py, PyAny>> {
    use pyo3::IntoPyObjectExt;
    Ok(match v {
        serde_json::Value::Number(n) => match n.as_u64() {
            Some(u) => u.into_bound_py_any(py)?,
            None => n.as_f64().unwrap_or(f64::NAN).into_bound_py_any(py)?,
        },
        serde_json::Value::Null if inf_if_null => f64::INFINITY.into_bound_py_any(py)?,
        serde_json::Value::Null => py.None().into_bound(py),
        serde_json::Value::Bool(b) => b.into_bound_py_any(py)?,
        serde_json::Value::String(s) => s.into_bound_py_any(py)?,
        serde_json::Value::Array(a) => {
            let items: PyResult<Vec<_>> = a.into_iter().map(|x| json_to_py(py, x, false)).collect();
            pyo3::types::PyList::new(py, items?)?.into_any()
        }
        serde_json::Value::Object(_) => v.to_string().into_bound_py_any(py)?,
    })
}

fn set_json(
    d: &Bound<'_, PyDict>,
    k: &str,
    v: serde_json::Value,
    inf_if_null: bool,
) -> PyResult<()> {
    d.set_item(k, json_to_py(d.py(), v, inf_if_null)?)
}

/// An RGB frame (height, width, 3) of one world, rendered with the GIL released.
fn render_frame<'py>(
    py: Python<'py>,
    env: &SwarmEnv,
    width: usize,
    height: usize,
) -> PyResult<Bound<'py, PyAny>> {
    let bytes = width.checked_mul(height).and_then(|p| p.checked_mul(3));
    if width == 0 || height == 0 || width > 8192 || height > 8192 || bytes.is_none() {
        return Err(PyValueError::new_err(format!(
            "render size must be within 1..=8192, got {width}x{height}"
        )));
    }
    let mut buf = vec![0u8; bytes.unwrap_or(0)];
    py.detach(|| env.render(width, height, &mut buf))
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    Ok(PyArray1::from_vec(py, buf)
        .reshape([height, width, 3])?
        .into_any())
}

/// Validates a scenario configuration given as JSON; raises `ValueError` naming the field.
#[pyfunction]
fn validate_config(config_json: &str) -> PyResult<()> {
    ScenarioConfig::from_json(config_json)
        .map(|_| ())
        .map_err(config_err)
}

/// The built-in presets (`"paper"`, `"random"`, `"hard"`, `"quadrotor"`, `"large"`) as JSON: the single
/// source of the defaults. `n_groups` sizes the `large` grid (default 300 diamonds = 1,200
/// drones).
#[pyfunction]
#[pyo3(signature = (name, n_groups=None))]
fn preset_config_json(name: &str, n_groups: Option<usize>) -> PyResult<String> {
    if n_groups.is_some() && name != "large" {
        return Err(PyValueError::new_err(
            "n_groups: only the \"large\" preset is sized by n_groups",
        ));
    }
    if name == "large" {
        let cfg = ScenarioConfig::large_with(n_groups.unwrap_or(300));
        cfg.validate().map_err(config_err)?;
        return Ok(cfg.to_json());
    }
    ScenarioConfig::preset(name)
        .map(|c| c.to_json())
        .ok_or_else(|| {
            PyValueError::new_err(format!(
                "unknown scenario {name:?}: expected \"paper\", \"random\", \"hard\", \"quadrotor\", \"field\" or \"large\""
            ))
        })
}

/// A quadrotor parameter preset (`"px4_sih_quadx"`, `"crazyflie"`) as JSON.
#[pyfunction]
fn quadrotor_preset_json(name: &str) -> PyResult<String> {
    let p = match name {
        "px4_sih_quadx" => QuadrotorParams::px4_sih_quadx(),
        "crazyflie" => QuadrotorParams::crazyflie(),
        _ => {
            return Err(PyValueError::new_err(format!(
                "unknown quadrotor preset {name:?}: expected \"px4_sih_quadx\" or \"crazyflie\""
            )))
        }
    };
    serde_json::to_string(&p).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// One quadrotor's rigid-body dynamics alone (for tests against outside references): from
/// `state0` = (p, v, q = (w, x, y, z), ω, η), 17 values, one RK4 step of `dt` seconds per row
/// of `rotor_speed_commands` (K, 4) rad/s, each held over its step (no flight controller).
/// Returns the states (K + 1, 17).
#[pyfunction]
fn quadrotor_rollout<'py>(
    py: Python<'py>,
    params_json: &str,
    dt: f64,
    state0: PyReadonlyArray1<'py, f64>,
    rotor_speed_commands: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyAny>> {
    let params: QuadrotorParams = serde_json::from_str(params_json)
        .map_err(|e| PyValueError::new_err(format!("params_json: cannot parse: {e}")))?;
    let mut cfg = ScenarioConfig::quadrotor();
    cfg.dynamics.quadrotor = params;
    cfg.validate().map_err(config_err)?;
    if !(dt.is_finite() && dt > 0.0) {
        return Err(PyValueError::new_err(format!(
            "dt must be positive and finite, got {dt}"
        )));
    }
    let s = state0.as_array();
    if s.len() != 17 || !s.iter().all(|x| x.is_finite()) {
        return Err(PyValueError::new_err(
            "state0 must hold 17 finite values (p, v, q, ω, η)",
        ));
    }
    let qn = (s[6] * s[6] + s[7] * s[7] + s[8] * s[8] + s[9] * s[9]).sqrt();
    if (qn - 1.0).abs() > 1e-9 {
        return Err(PyValueError::new_err(format!(
            "state0: the quaternion must be unit, has norm {qn}"
        )));
    }
    let cmds = rotor_speed_commands.as_array();
    if cmds.ncols() != 4 || !cmds.iter().all(|x| x.is_finite()) {
        return Err(PyValueError::new_err(
            "rotor_speed_commands must have shape (K, 4) with finite values",
        ));
    }
    let model = QuadModel::new(&cfg.dynamics.quadrotor, dt);
    let mut p = Vector3::new(s[0], s[1], s[2]);
    let mut v = Vector3::new(s[3], s[4], s[5]);
    let mut att = Attitude {
        q: [s[6], s[7], s[8], s[9]],
        omega: Vector3::new(s[10], s[11], s[12]),
        rotor_speeds: [s[13], s[14], s[15], s[16]],
    };
    let rows: Vec<[f64; 4]> = cmds
        .rows()
        .into_iter()
        .map(|r| [r[0], r[1], r[2], r[3]])
        .collect();
    let out = py.detach(|| {
        let mut out = Vec::with_capacity(17 * (rows.len() + 1));
        let mut push = |p: &Vector3<f64>, v: &Vector3<f64>, a: &Attitude| {
            out.extend(p.iter().chain(v.iter()).copied());
            out.extend(a.q);
            out.extend(a.omega.iter().copied());
            out.extend(a.rotor_speeds);
        };
        push(&p, &v, &att);
        for c in &rows {
            model.rk4_step(&mut p, &mut v, &mut att, c, Vector3::zeros(), dt);
            push(&p, &v, &att);
        }
        out
    });
    let k = rows.len() + 1;
    Ok(PyArray1::from_vec(py, out).reshape([k, 17])?.into_any())
}

/// The multi-agent environment core: one world, N drones. The Python classes in
/// `swarm_env` wrap it into PettingZoo / Gymnasium APIs.
#[pyclass(module = "swarm_env._core", name = "CoreEnv")]
struct CoreEnv {
    inner: SwarmEnv,
    actions: Vec<f32>,
}

impl CoreEnv {
    fn obs_array<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let n = self.inner.n_drones();
        let d = self.inner.obs_dim();
        Ok(PyArray1::from_slice(py, self.inner.observations())
            .reshape([n, d])?
            .into_any())
    }
}

#[pymethods]
impl CoreEnv {
    #[new]
    #[pyo3(signature = (config_json, seed = 0))]
    fn new(config_json: &str, seed: u64) -> PyResult<Self> {
        let cfg = ScenarioConfig::from_json(config_json).map_err(config_err)?;
        let inner = SwarmEnv::new(cfg, seed).map_err(config_err)?;
        let n = inner.n_drones() * inner.action_dim();
        Ok(Self {
            inner,
            actions: vec![0.0; n],
        })
    }

    /// Number of drones N.
    #[getter]
    fn n_drones(&self) -> usize {
        self.inner.n_drones()
    }
    /// Length of one agent's observation.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.inner.obs_dim()
    }
    /// Length of one agent's action (3 for accelerations, 4 for the quadrotor's other levels).
    #[getter]
    fn action_dim(&self) -> usize {
        self.inner.action_dim()
    }
    /// Length of the global state.
    #[getter]
    fn state_dim(&self) -> usize {
        self.inner.state_dim()
    }
    /// Control step index k.
    #[getter]
    fn step_index(&self) -> usize {
        self.inner.world.k
    }
    /// True once every drone is terminated or truncated.
    #[getter]
    fn done(&self) -> bool {
        self.inner.status() == Status::Done
    }
    /// True after the first reset.
    #[getter]
    fn started(&self) -> bool {
        self.inner.status() != Status::NeedsReset
    }
    #[getter]
    fn episode_seed(&self) -> u64 {
        self.inner.episode_seed()
    }
    /// How pairs of nearby drones are found: `"grid"` (the default, O(N) per step) or
    /// `"all_pairs"` (the O(N²) reference; bit-identical results).
    #[getter]
    fn pair_search(&self) -> &'static str {
        match self.inner.pair_search() {
            swarm_core::world::spatial::PairSearch::Grid => "grid",
            swarm_core::world::spatial::PairSearch::AllPairs => "all_pairs",
        }
    }
    /// Selects the pair search (`"grid"` or `"all_pairs"`).
    fn set_pair_search(&mut self, v: &str) -> PyResult<()> {
        let s = match v {
            "grid" => swarm_core::world::spatial::PairSearch::Grid,
            "all_pairs" => swarm_core::world::spatial::PairSearch::AllPairs,
            other => {
                return Err(PyValueError::new_err(format!(
                    "pair_search must be \"grid\" or \"all_pairs\", got {other:?}"
                )))
            }
        };
        self.inner.set_pair_search(s);
        Ok(())
    }
    /// The validated configuration as JSON.
    fn config_json(&self) -> String {
        self.inner.config().to_json()
    }

    /// Starts an episode; `seed=None` continues the seed sequence. Returns observations (N, D).
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Bound<'py, PyAny>> {
        self.inner.reset(seed);
        self.obs_array(py)
    }

    /// Steps with normalised actions, shape (N, A) float32 (A = `action_dim`; rows of crashed
    /// drones ignored).
    /// Returns (obs (N, D) float32, rewards list[float], terminated list[bool],
    /// truncated list[bool], acting list[bool], causes list[int]).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<(
        Bound<'py, PyAny>,
        Vec<f64>,
        Vec<bool>,
        Vec<bool>,
        Vec<bool>,
        Vec<u8>,
    )> {
        let (n, a) = (self.inner.n_drones(), self.inner.action_dim());
        let shape = actions.shape();
        if shape != [n, a] {
            return Err(PyValueError::new_err(format!(
                "actions must have shape ({n}, {a}), got {shape:?}"
            )));
        }
        match actions.as_slice() {
            Ok(s) => self.actions.copy_from_slice(s),
            Err(_) => {
                for (k, v) in actions.as_array().iter().enumerate() {
                    self.actions[k] = *v;
                }
            }
        }
        let (inner, acts) = (&mut self.inner, &self.actions);
        py.detach(|| inner.step(acts)).map_err(env_err)?;
        let e = &self.inner;
        Ok((
            self.obs_array(py)?,
            e.rewards().to_vec(),
            e.terminated().to_vec(),
            e.truncated().to_vec(),
            e.acting().to_vec(),
            e.causes().iter().map(|c| *c as u8).collect(),
        ))
    }

    /// Current observations (N, D) float32 (a fresh array).
    fn observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.obs_array(py)
    }

    /// Which drones are alive.
    fn alive(&self) -> Vec<bool> {
        self.inner.alive().to_vec()
    }

    /// The global state (S,) float32.
    fn state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        let mut buf = vec![0.0f32; self.inner.state_dim()];
        self.inner.write_state(&mut buf);
        PyArray1::from_vec(py, buf)
    }

    /// The episode's metrics so far (SPEC §5) as a dict.
    fn metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        metrics_dict(py, &self.inner.metrics())
    }

    /// Drone positions (N, 3), velocities (N, 3) and nominal slots (N, 3), m and m/s.
    fn drone_states<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let w = &self.inner.world;
        let n = w.n_drones();
        let flat = |f: &dyn Fn(usize) -> [f64; 3]| -> Vec<f64> { (0..n).flat_map(f).collect() };
        let p = flat(&|i| w.pos[i].into());
        let v = flat(&|i| w.vel[i].into());
        let s = flat(&|i| w.slot(i).into());
        Ok((
            PyArray1::from_vec(py, p).reshape([n, 3])?.into_any(),
            PyArray1::from_vec(py, v).reshape([n, 3])?.into_any(),
            PyArray1::from_vec(py, s).reshape([n, 3])?.into_any(),
        ))
    }

    /// True obstacle positions (M, 3), and the estimates' positions (T, 3), velocities (T, 3)
    /// and horizon-end predictions (T, 3): T = M filters (one per obstacle, in obstacle order)
    /// with `position` sensing, the T confirmed tracks (order of creation) with
    /// `range_bearing`.
    #[allow(clippy::type_complexity)]
    fn obstacle_states<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(
        Bound<'py, PyAny>,
        Bound<'py, PyAny>,
        Bound<'py, PyAny>,
        Bound<'py, PyAny>,
    )> {
        let w = &self.inner.world;
        let h = w.cfg.horizon;
        let mk = |v: Vec<f64>| -> PyResult<Bound<'py, PyAny>> {
            let rows = v.len() / 3;
            Ok(PyArray1::from_vec(py, v).reshape([rows, 3])?.into_any())
        };
        Ok((
            mk(w.obstacles
                .iter()
                .flat_map(|o| <[f64; 3]>::from(o.pos))
                .collect())?,
            mk(w.filters
                .iter()
                .flat_map(|f| <[f64; 3]>::from(f.position()))
                .collect())?,
            mk(w.filters
                .iter()
                .flat_map(|f| <[f64; 3]>::from(f.velocity()))
                .collect())?,
            mk(w.filters
                .iter()
                .flat_map(|f| <[f64; 3]>::from(f.predict_position(h)))
                .collect())?,
        ))
    }

    /// The confirmed tracks (`range_bearing` sensing; empty with `position`): `id` (T,)
    /// int64, `position` (T, 3), `velocity` (T, 3), `covariance` (T, 6, 6) and `hit` (T,)
    /// bool (a measurement updated it this step); rows aligned with `obstacle_states`'
    /// estimates.
    fn tracks<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let w = &self.inner.world;
        let t = w.filters.len().min(w.track_ids.len());
        let d = PyDict::new(py);
        let ids: Vec<i64> = w.track_ids[..t].iter().map(|&i| i as i64).collect();
        d.set_item("id", PyArray1::from_vec(py, ids))?;
        let fs = &w.filters[..t];
        let pos: Vec<f64> = fs
            .iter()
            .flat_map(|f| <[f64; 3]>::from(f.position()))
            .collect();
        let vel: Vec<f64> = fs
            .iter()
            .flat_map(|f| <[f64; 3]>::from(f.velocity()))
            .collect();
        // nalgebra is column-major; a symmetric matrix reads the same either way.
        let cov: Vec<f64> = fs
            .iter()
            .flat_map(|f| f.covariance().iter().copied().collect::<Vec<_>>())
            .collect();
        d.set_item("position", PyArray1::from_vec(py, pos).reshape([t, 3])?)?;
        d.set_item("velocity", PyArray1::from_vec(py, vel).reshape([t, 3])?)?;
        d.set_item(
            "covariance",
            PyArray1::from_vec(py, cov).reshape([t, 6, 6])?,
        )?;
        d.set_item("hit", w.track_hit[..t].to_vec())?;
        Ok(d)
    }

    /// This step's detections of every drone (`range_bearing` sensing; empty with
    /// `position`), drone by drone in the order the tracker took them: `z` (K, 3) world
    /// position, m; `covariance` (K, 3, 3) its converted covariance, m²; `rbe` (K, 3) the raw
    /// range m, azimuth and elevation rad; `drone` (K,) the sensing drone; `source` (K,) the
    /// obstacle measured, −1 for clutter (ground truth: the tracker never reads it).
    fn scan<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let sc = &self.inner.world.scan;
        let k = sc.len();
        let d = PyDict::new(py);
        let z: Vec<f64> = sc.iter().flat_map(|x| <[f64; 3]>::from(x.z)).collect();
        let cov: Vec<f64> = sc
            .iter()
            .flat_map(|x| x.cov.iter().copied().collect::<Vec<_>>())
            .collect();
        let rbe: Vec<f64> = sc.iter().flat_map(|x| x.rbe).collect();
        let drone: Vec<i64> = sc.iter().map(|x| i64::from(x.drone)).collect();
        let source: Vec<i64> = sc.iter().map(|x| x.source.map_or(-1, i64::from)).collect();
        d.set_item("z", PyArray1::from_vec(py, z).reshape([k, 3])?)?;
        d.set_item(
            "covariance",
            PyArray1::from_vec(py, cov).reshape([k, 3, 3])?,
        )?;
        d.set_item("rbe", PyArray1::from_vec(py, rbe).reshape([k, 3])?)?;
        d.set_item("drone", PyArray1::from_vec(py, drone))?;
        d.set_item("source", PyArray1::from_vec(py, source))?;
        Ok(d)
    }

    /// An RGB frame (height, width, 3) uint8: top view and side view.
    #[pyo3(signature = (width = 800, height = 400))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        width: usize,
        height: usize,
    ) -> PyResult<Bound<'py, PyAny>> {
        render_frame(py, &self.inner, width, height)
    }

    /// Pickle support: `CoreEnv(config_json)` then `__setstate__(bytes)`.
    fn __getnewargs__(&self) -> (String, u64) {
        (self.inner.config().to_json(), 0)
    }
    fn __getstate__<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &self.inner.to_state_bytes())
    }
    fn __setstate__(&mut self, state: &[u8]) -> PyResult<()> {
        self.inner = SwarmEnv::from_state_bytes(state).map_err(config_err)?;
        self.actions = vec![0.0; self.inner.action_dim() * self.inner.n_drones()];
        Ok(())
    }
}

/// Validates an expert configuration given as JSON; raises `ValueError` naming the field.
#[pyfunction]
fn validate_expert_config(config_json: &str) -> PyResult<()> {
    ExpertConfig::from_json(config_json)
        .map(|_| ())
        .map_err(config_err)
}

/// The expert presets (`"paper"`, `"adaptive"`, `"adaptive_legacy"`) as JSON.
#[pyfunction]
fn expert_preset_json(name: &str) -> PyResult<String> {
    match name {
        "paper" => Ok(ExpertConfig::paper().to_json()),
        "adaptive" => Ok(ExpertConfig::adaptive().to_json()),
        "adaptive_legacy" => Ok(ExpertConfig::adaptive_legacy().to_json()),
        other => Err(PyValueError::new_err(format!(
            "unknown expert preset {other:?}: expected \"paper\", \"adaptive\" or \"adaptive_legacy\""
        ))),
    }
}

/// Runs one expert episode per seed in Rust (GIL released, episodes in parallel) and returns
/// the list of metrics dicts in seed order.
#[pyfunction]
fn evaluate_expert<'py>(
    py: Python<'py>,
    scenario_json: &str,
    expert_json: &str,
    seeds: Vec<u64>,
) -> PyResult<Vec<Bound<'py, PyDict>>> {
    let sc = ScenarioConfig::from_json(scenario_json).map_err(config_err)?;
    let ex = ExpertConfig::from_json(expert_json).map_err(config_err)?;
    let res = py
        .detach(|| expert::evaluate_seeds(&sc, &ex, &seeds))
        .map_err(config_err)?;
    res.iter().map(|m| metrics_dict(py, m)).collect()
}

/// Benchmark of the MPC backends: records every MPC problem of one closed-loop episode per
/// seed (with the expert's own backend), then times the fast and the Clarabel backends on
/// the same problems, `repeats` times, interleaved. Returns a JSON list, one object per
/// backend (`backend`, `solves`, `mean_us`, `median_us`, `p95_us`, `unconstrained_share`,
/// `mean_iterations`, `failed`). GIL released.
#[pyfunction]
#[pyo3(signature = (scenario_json, expert_json, seeds, repeats = 3))]
fn bench_mpc_backends(
    py: Python<'_>,
    scenario_json: &str,
    expert_json: &str,
    seeds: Vec<u64>,
    repeats: usize,
) -> PyResult<String> {
    let sc = ScenarioConfig::from_json(scenario_json).map_err(config_err)?;
    let ex = ExpertConfig::from_json(expert_json).map_err(config_err)?;
    if !(1..=1000).contains(&repeats) {
        return Err(PyValueError::new_err(format!(
            "repeats must be in 1..=1000, got {repeats}"
        )));
    }
    if seeds.is_empty() || seeds.len() > 1000 {
        return Err(PyValueError::new_err(format!(
            "seeds must hold 1..=1000 seeds, got {}",
            seeds.len()
        )));
    }
    let res = py
        .detach(|| {
            let (params, inst) =
                swarm_core::control::expert::bench::record_instances(&sc, &ex, &seeds)?;
            swarm_core::control::expert::bench::time_backends(&params, &inst, repeats)
        })
        .map_err(config_err)?;
    serde_json::to_string(&res).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// The MPC problems of one closed-loop episode per seed (as [`bench_mpc_backends`] records
/// them) with both backends' solutions: a dict with `params` (the QP's `ts`, `horizon`,
/// `q_pos`, `q_vel`, `r`, `max_acc`, `max_acc_z`), `drone` (n,), `x0` (n, 6), `x_ref`
/// (n, N, 6) and `u_fast`, `u_clarabel` (n, N, 3) whole input sequences (m/s², zeros where a
/// solve failed). For checking the QP against an outside solver. GIL released.
#[pyfunction]
fn record_mpc_problems<'py>(
    py: Python<'py>,
    scenario_json: &str,
    expert_json: &str,
    seeds: Vec<u64>,
) -> PyResult<Bound<'py, PyDict>> {
    let sc = ScenarioConfig::from_json(scenario_json).map_err(config_err)?;
    let ex = ExpertConfig::from_json(expert_json).map_err(config_err)?;
    if seeds.is_empty() || seeds.len() > 1000 {
        return Err(PyValueError::new_err(format!(
            "seeds must hold 1..=1000 seeds, got {}",
            seeds.len()
        )));
    }
    let (params, inst, [u_fast, u_clarabel]) = py
        .detach(|| {
            let (params, inst) =
                swarm_core::control::expert::bench::record_instances(&sc, &ex, &seeds)?;
            let sols = swarm_core::control::expert::bench::solve_instances(&params, &inst)?;
            Ok::<_, ConfigError>((params, inst, sols))
        })
        .map_err(config_err)?;
    let (n, h) = (inst.len(), params.horizon);
    let d = PyDict::new(py);
    let p = PyDict::new(py);
    p.set_item("ts", params.ts)?;
    p.set_item("horizon", h)?;
    p.set_item("q_pos", params.q_pos)?;
    p.set_item("q_vel", params.q_vel)?;
    p.set_item("r", params.r)?;
    p.set_item("max_acc", params.max_acc)?;
    p.set_item("max_acc_z", params.max_acc_z)?;
    d.set_item("params", p)?;
    let drone: Vec<u64> = inst.iter().map(|m| m.drone as u64).collect();
    let x0: Vec<f64> = inst.iter().flat_map(|m| m.x0).collect();
    let x_ref: Vec<f64> = inst
        .iter()
        .flat_map(|m| m.x_ref.iter().flatten().copied())
        .collect();
    d.set_item("drone", PyArray1::from_vec(py, drone))?;
    d.set_item("x0", PyArray1::from_vec(py, x0).reshape([n, 6])?)?;
    d.set_item("x_ref", PyArray1::from_vec(py, x_ref).reshape([n, h, 6])?)?;
    d.set_item("u_fast", PyArray1::from_vec(py, u_fast).reshape([n, h, 3])?)?;
    d.set_item(
        "u_clarabel",
        PyArray1::from_vec(py, u_clarabel).reshape([n, h, 3])?,
    )?;
    Ok(d)
}

/// The hybrid PSO-MPC expert (and its ablations) for the scenario of a `CoreEnv`.
#[pyclass(module = "swarm_env._core", name = "Expert")]
struct PyExpert {
    inner: Expert,
}

#[pymethods]
impl PyExpert {
    #[new]
    fn new(config_json: &str, env: PyRef<'_, CoreEnv>) -> PyResult<Self> {
        let cfg = ExpertConfig::from_json(config_json).map_err(config_err)?;
        Ok(Self {
            inner: Expert::new(cfg, &env.inner).map_err(config_err)?,
        })
    }

    fn config_json(&self) -> String {
        self.inner.config().to_json()
    }

    /// The normalised actions (N, 3) float32 for the env's current state (rows of crashed
    /// drones are zero). Advances the controller once per env step.
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        env: &Bound<'py, CoreEnv>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let mut env = env.borrow_mut();
        let n = env.inner.n_drones();
        let inner = &mut self.inner;
        let core = &mut env.inner;
        let out: Vec<f32> = py
            .detach(|| inner.act(core).map(|a| a.to_vec()))
            .map_err(env_err)?;
        Ok(PyArray1::from_vec(py, out).reshape([n, 3])?.into_any())
    }

    /// Runs the env's current episode to its end with the expert in the loop (GIL released).
    /// With `record=True` returns the per-step trace as a dict of arrays, else None.
    #[pyo3(signature = (env, record = false))]
    fn run_episode<'py>(
        &mut self,
        py: Python<'py>,
        env: &Bound<'py, CoreEnv>,
        record: bool,
    ) -> PyResult<Option<Bound<'py, PyDict>>> {
        let mut env = env.borrow_mut();
        let inner = &mut self.inner;
        let core = &mut env.inner;
        let mut trace = Trace::default();
        py.detach(|| {
            expert::run_episode(core, inner, if record { Some(&mut trace) } else { None })
        })
        .map_err(env_err)?;
        if !record {
            return Ok(None);
        }
        let d = PyDict::new(py);
        let (t, n, m, g) = (
            trace.steps,
            trace.n_drones,
            trace.n_obstacles,
            trace.n_groups,
        );
        d.set_item("t", PyArray1::from_vec(py, trace.t))?;
        d.set_item(
            "drones",
            PyArray1::from_vec(py, trace.drones).reshape([t, n, 3])?,
        )?;
        d.set_item(
            "alive",
            PyArray1::from_vec(py, trace.alive).reshape([t, n])?,
        )?;
        d.set_item(
            "obstacles",
            PyArray1::from_vec(py, trace.obstacles).reshape([t, m, 3])?,
        )?;
        d.set_item(
            "estimates",
            PyArray1::from_vec(py, trace.estimates).reshape([t, m, 3])?,
        )?;
        d.set_item(
            "shift",
            PyArray1::from_vec(py, trace.shift).reshape([t, g, 3])?,
        )?;
        d.set_item(
            "accel",
            PyArray1::from_vec(py, trace.accel).reshape([t, n, 3])?,
        )?;
        d.set_item("phase", PyArray1::from_vec(py, trace.phase))?;
        d.set_item("pso_ran", PyArray1::from_vec(py, trace.pso_ran))?;
        d.set_item(
            "min_obstacle_distance",
            PyArray1::from_vec(py, trace.min_obstacle_distance),
        )?;
        d.set_item(
            "slots",
            PyArray1::from_vec(py, trace.slots).reshape([t, n, 3])?,
        )?;
        d.set_item(
            "estimate_cov",
            PyArray1::from_vec(py, trace.estimate_cov).reshape([t, m, 3, 3])?,
        )?;
        d.set_item(
            "predictions",
            PyArray1::from_vec(py, trace.predictions).reshape([t, m, trace.prediction_len, 3])?,
        )?;
        d.set_item(
            "plans",
            PyArray1::from_vec(py, trace.plans).reshape([t, n, trace.plan_len, 3])?,
        )?;
        d.set_item("onset", PyArray1::from_vec(py, trace.onset))?;
        d.set_item(
            "causes",
            PyArray1::from_vec(py, trace.causes).reshape([t, n])?,
        )?;
        Ok(Some(d))
    }

    /// Makes every MPC solve fail (tests the u = 0 fallback).
    fn _force_mpc_failure(&mut self, on: bool) {
        self.inner.force_mpc_failure_for_test(on);
    }
}

/// E worlds stepped in one call (GIL released), auto-reset inside Rust. Rows are drones:
/// row e·N + i is drone i of world e. See `swarm_core::env::batch` for the episode-end rule.
#[pyclass(module = "swarm_env._core", name = "BatchEnv")]
struct PyBatchEnv {
    inner: BatchEnv,
    actions: Vec<f32>,
}

impl PyBatchEnv {
    fn read_actions(&mut self, actions: &PyReadonlyArray2<'_, f32>) -> PyResult<()> {
        let (rows, a) = (self.inner.rows(), self.inner.action_dim());
        if actions.shape() != [rows, a] {
            return Err(PyValueError::new_err(format!(
                "actions must have shape ({rows}, {a}), got {:?}",
                actions.shape()
            )));
        }
        match actions.as_slice() {
            Ok(s) => self.actions.copy_from_slice(s),
            Err(_) => self
                .actions
                .iter_mut()
                .zip(actions.as_array().iter())
                .for_each(|(d, s)| *d = *s),
        }
        Ok(())
    }
}

#[pymethods]
impl PyBatchEnv {
    #[new]
    fn new(config_json: &str, seeds: Vec<u64>) -> PyResult<Self> {
        let cfg = ScenarioConfig::from_json(config_json).map_err(config_err)?;
        let inner = BatchEnv::new(&cfg, &seeds).map_err(config_err)?;
        Ok(Self {
            actions: vec![0.0; inner.action_dim() * inner.rows()],
            inner,
        })
    }
    #[getter]
    fn num_worlds(&self) -> usize {
        self.inner.num_worlds()
    }
    #[getter]
    fn n_drones(&self) -> usize {
        self.inner.n_drones()
    }
    #[getter]
    fn obs_dim(&self) -> usize {
        self.inner.obs_dim()
    }
    #[getter]
    fn action_dim(&self) -> usize {
        self.inner.action_dim()
    }
    #[getter]
    fn rows(&self) -> usize {
        self.inner.rows()
    }
    /// Runs worlds on rayon's thread pool (default for ≥ 64 worlds).
    fn set_parallel(&mut self, on: bool) {
        self.inner.set_parallel(on);
    }

    /// When episodes end: `"first_crash"` (default) or `"all_done"` (crashed drones sit out,
    /// zero observation and reward, until every drone has crashed or the time limit).
    #[getter]
    fn end_rule(&self) -> &'static str {
        match self.inner.end_rule() {
            EndRule::FirstCrash => "first_crash",
            EndRule::AllDone => "all_done",
        }
    }
    #[setter]
    fn set_end_rule(&mut self, rule: &str) -> PyResult<()> {
        let r = match rule {
            "first_crash" => EndRule::FirstCrash,
            "all_done" => EndRule::AllDone,
            other => {
                return Err(PyValueError::new_err(format!(
                    "end_rule must be 'first_crash' or 'all_done', got {other:?}"
                )))
            }
        };
        self.inner.set_end_rule(r);
        Ok(())
    }

    /// Resets the listed worlds, each with the next seed of its own sequence; returns the
    /// observations (rows, D) of every world.
    fn reset_worlds<'py>(
        &mut self,
        py: Python<'py>,
        worlds: Vec<usize>,
    ) -> PyResult<Bound<'py, PyAny>> {
        self.inner.reset_worlds(&worlds).map_err(config_err)?;
        self.observations(py)
    }

    /// Resets every world (`seeds`: one per world, or None to continue each sequence);
    /// returns the observations (rows, D).
    #[pyo3(signature = (seeds = None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Option<Vec<u64>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        self.inner.reset(seeds.as_deref()).map_err(config_err)?;
        self.observations(py)
    }

    /// Fresh (rows, D) float32 observations.
    fn observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let mut buf = vec![0.0f32; self.inner.rows() * self.inner.obs_dim()];
        self.inner.write_observations(&mut buf);
        Ok(PyArray1::from_vec(py, buf)
            .reshape([self.inner.rows(), self.inner.obs_dim()])?
            .into_any())
    }

    /// Steps every world (GIL released). Returns fresh arrays: (obs (rows, D) f32,
    /// rewards (rows,) f32, terminated (rows,) bool, truncated (rows,) bool) and the list of
    /// worlds whose episode ended (and were reset) in this step.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<(
        Bound<'py, PyAny>,
        Bound<'py, PyArray1<f32>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Vec<usize>,
    )> {
        self.read_actions(&actions)?;
        let (inner, acts) = (&mut self.inner, &self.actions);
        py.detach(|| inner.step(acts)).map_err(env_err)?;
        let rows = self.inner.rows();
        let (mut r, mut te, mut tr) = (vec![0.0f32; rows], vec![false; rows], vec![false; rows]);
        self.inner.write_step(&mut r, &mut te, &mut tr);
        let ended = (0..self.inner.num_worlds())
            .filter(|&e| self.inner.ended(e))
            .collect();
        Ok((
            self.observations(py)?,
            PyArray1::from_vec(py, r),
            PyArray1::from_vec(py, te),
            PyArray1::from_vec(py, tr),
            ended,
        ))
    }

    /// Steps and writes into caller-owned buffers (no allocation): obs (rows, D) f32,
    /// rewards (rows,) f32, terminated and truncated (rows,) bool. Returns the ended worlds.
    /// With `final_rows`, the rows of a world whose episode ended hold that episode's final
    /// observations (the step's outcome) instead of the reset ones.
    #[pyo3(signature = (actions, obs, rewards, terminated, truncated, final_rows = false))]
    #[allow(clippy::too_many_arguments)]
    fn step_into(
        &mut self,
        py: Python<'_>,
        actions: PyReadonlyArray2<'_, f32>,
        mut obs: PyReadwriteArray2<'_, f32>,
        mut rewards: PyReadwriteArray1<'_, f32>,
        mut terminated: PyReadwriteArray1<'_, bool>,
        mut truncated: PyReadwriteArray1<'_, bool>,
        final_rows: bool,
    ) -> PyResult<Vec<usize>> {
        let (rows, d) = (self.inner.rows(), self.inner.obs_dim());
        if obs.shape() != [rows, d]
            || rewards.len() != rows
            || terminated.len() != rows
            || truncated.len() != rows
        {
            return Err(PyValueError::new_err(format!(
                "buffers must be obs ({rows}, {d}) and (rows,) = ({rows},) for rewards and flags"
            )));
        }
        self.read_actions(&actions)?;
        let contiguous = |e: numpy::AsSliceError| {
            PyValueError::new_err(format!("buffers must be C-contiguous: {e}"))
        };
        let (o, r, te, tr) = (
            obs.as_slice_mut().map_err(contiguous)?,
            rewards.as_slice_mut().map_err(contiguous)?,
            terminated.as_slice_mut().map_err(contiguous)?,
            truncated.as_slice_mut().map_err(contiguous)?,
        );
        let (inner, acts) = (&mut self.inner, &self.actions);
        py.detach(|| -> Result<(), swarm_core::EnvError> {
            inner.step(acts)?;
            if final_rows {
                inner.write_step_observations(o);
            } else {
                inner.write_observations(o);
            }
            inner.write_step(r, te, tr);
            Ok(())
        })
        .map_err(env_err)?;
        Ok((0..self.inner.num_worlds())
            .filter(|&e| self.inner.ended(e))
            .collect())
    }

    /// World e's final observations (N, D) of the episode that ended in the last step.
    fn final_observations<'py>(&self, py: Python<'py>, e: usize) -> PyResult<Bound<'py, PyAny>> {
        self.check_world(e)?;
        let (n, d) = (self.inner.n_drones(), self.inner.obs_dim());
        Ok(PyArray1::from_slice(py, self.inner.final_observations(e))
            .reshape([n, d])?
            .into_any())
    }

    /// The current observations (len(worlds), N, D) float32 of the listed worlds.
    fn observations_of<'py>(
        &self,
        py: Python<'py>,
        worlds: Vec<usize>,
    ) -> PyResult<Bound<'py, PyAny>> {
        for &e in &worlds {
            self.check_world(e)?;
        }
        let (n, d) = (self.inner.n_drones(), self.inner.obs_dim());
        let mut buf = Vec::with_capacity(worlds.len() * n * d);
        for &e in &worlds {
            buf.extend_from_slice(self.inner.world(e).observations());
        }
        Ok(PyArray1::from_vec(py, buf)
            .reshape([worlds.len(), n, d])?
            .into_any())
    }

    /// The current global states (len(worlds), S) float32 of the listed worlds.
    fn states_of<'py>(&self, py: Python<'py>, worlds: Vec<usize>) -> PyResult<Bound<'py, PyAny>> {
        for &e in &worlds {
            self.check_world(e)?;
        }
        let s = self.inner.state_dim();
        let mut buf = vec![0.0f32; worlds.len() * s];
        for (&e, o) in worlds.iter().zip(buf.chunks_mut(s.max(1))) {
            self.inner.world(e).write_state(o);
        }
        Ok(PyArray1::from_vec(py, buf)
            .reshape([worlds.len(), s])?
            .into_any())
    }

    /// Length S of one world's global state.
    #[getter]
    fn state_dim(&self) -> usize {
        self.inner.state_dim()
    }

    /// Every world's global state (E, S) float32 (a fresh array): the centralised critic's input.
    /// With `final_rows`, a world whose episode ended in the last step gives its final state.
    #[pyo3(signature = (final_rows = false))]
    fn states<'py>(&self, py: Python<'py>, final_rows: bool) -> PyResult<Bound<'py, PyAny>> {
        let (e, s) = (self.inner.num_worlds(), self.inner.state_dim());
        let mut buf = vec![0.0f32; e * s];
        if final_rows {
            self.inner.write_step_states(&mut buf);
        } else {
            self.inner.write_states(&mut buf);
        }
        Ok(PyArray1::from_vec(py, buf).reshape([e, s])?.into_any())
    }

    /// World e's global state (S,) at the end of the episode that ended in the last step.
    fn final_state<'py>(&self, py: Python<'py>, e: usize) -> PyResult<Bound<'py, PyArray1<f32>>> {
        self.check_world(e)?;
        Ok(PyArray1::from_slice(py, self.inner.final_state(e)))
    }

    /// Figures of world e's episode that ended in the last step.
    fn episode_end<'py>(&self, py: Python<'py>, e: usize) -> PyResult<Bound<'py, PyDict>> {
        self.check_world(e)?;
        let end = self.inner.episode_end(e);
        let d = PyDict::new(py);
        d.set_item("mean_return", end.mean_return)?;
        d.set_item("length", end.length)?;
        d.set_item("crashed", end.crashed)?;
        d.set_item("collisions", end.collisions)?;
        Ok(d)
    }

    /// World e's metrics at the end of the episode that ended in the last step.
    fn final_metrics<'py>(&self, py: Python<'py>, e: usize) -> PyResult<Bound<'py, PyDict>> {
        self.check_world(e)?;
        metrics_dict(py, self.inner.final_metrics(e))
    }

    /// World e's per-drone causes (0 none, 1 obstacle, 2 drone, 3 out of bounds, 4 ground)
    /// in the last step of the episode that ended.
    fn final_causes(&self, e: usize) -> PyResult<Vec<u8>> {
        self.check_world(e)?;
        Ok(self
            .inner
            .final_causes(e)
            .iter()
            .map(|c| *c as u8)
            .collect())
    }

    /// World e's metrics of its current episode.
    fn world_metrics<'py>(&self, py: Python<'py>, e: usize) -> PyResult<Bound<'py, PyDict>> {
        self.check_world(e)?;
        metrics_dict(py, &self.inner.world(e).metrics())
    }

    /// An RGB frame (height, width, 3) of world e.
    #[pyo3(signature = (e = 0, width = 800, height = 400))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        e: usize,
        width: usize,
        height: usize,
    ) -> PyResult<Bound<'py, PyAny>> {
        self.check_world(e)?;
        render_frame(py, self.inner.world(e), width, height)
    }
}

impl PyBatchEnv {
    fn check_world(&self, e: usize) -> PyResult<()> {
        if e < self.inner.num_worlds() {
            Ok(())
        } else {
            Err(PyValueError::new_err(format!(
                "world index {e} out of range (0..{})",
                self.inner.num_worlds()
            )))
        }
    }
}

/// One expert per world of a `BatchEnv`, acting in parallel over worlds (GIL released).
#[pyclass(module = "swarm_env._core", name = "BatchExpert")]
struct PyBatchExpert {
    inner: BatchExpert,
}

#[pymethods]
impl PyBatchExpert {
    #[new]
    fn new(config_json: &str, batch: PyRef<'_, PyBatchEnv>) -> PyResult<Self> {
        let cfg = ExpertConfig::from_json(config_json).map_err(config_err)?;
        Ok(Self {
            inner: BatchExpert::new(&cfg, &batch.inner).map_err(config_err)?,
        })
    }

    /// The expert's normalised actions (rows, 3) float32 for the batch's current state.
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        batch: &Bound<'py, PyBatchEnv>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let mut b = batch.borrow_mut();
        let rows = b.inner.rows();
        let (inner, core) = (&mut self.inner, &mut b.inner);
        let out: Vec<f32> = py
            .detach(|| inner.act(core).map(|a| a.to_vec()))
            .map_err(env_err)?;
        Ok(PyArray1::from_vec(py, out).reshape([rows, 3])?.into_any())
    }
}

// ---- safety shield -------------------------------------------------------------------------

/// Validates a shield configuration given as JSON; raises `ValueError` naming the field.
#[pyfunction]
fn validate_shield_config(config_json: &str) -> PyResult<()> {
    ShieldConfig::from_json(config_json)
        .map(|_| ())
        .map_err(config_err)
}

/// The default shield configuration as JSON (the single source of the defaults).
#[pyfunction]
fn shield_default_config_json() -> String {
    ShieldConfig::default().to_json()
}

fn shield_stats_dict<'py>(py: Python<'py>, s: &ShieldStats) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("decisions", s.decisions)?;
    d.set_item("interventions", s.interventions)?;
    d.set_item("infeasible", s.infeasible)?;
    d.set_item("solves", s.solves)?;
    d.set_item("solver_failures", s.solver_failures)?;
    d.set_item("constraints", s.constraints)?;
    let rate = if s.decisions > 0 {
        s.interventions as f64 / s.decisions as f64
    } else {
        0.0
    };
    d.set_item("intervention_rate", rate)?;
    Ok(d)
}

/// Copies a (rows, 3) float32 array into `buf`, or raises `ValueError` naming `actions`.
fn read_rows3(
    actions: &PyReadonlyArray2<'_, f32>,
    rows: usize,
    buf: &mut Vec<f32>,
) -> PyResult<()> {
    if actions.shape() != [rows, 3] {
        return Err(PyValueError::new_err(format!(
            "actions must have shape ({rows}, 3), got {:?}",
            actions.shape()
        )));
    }
    buf.clear();
    match actions.as_slice() {
        Ok(s) => buf.extend_from_slice(s),
        Err(_) => buf.extend(actions.as_array().iter().copied()),
    }
    Ok(())
}

fn shield_err(e: EnvError) -> PyErr {
    match e {
        EnvError::NeedsReset(_) => PyRuntimeError::new_err(e.to_string()),
        _ => PyValueError::new_err(format!("actions: {e}")),
    }
}

type ShieldOut<'py> = (
    Bound<'py, PyAny>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
);

/// The safety shield (swarm_core::control::shield) for the drones of a `CoreEnv`: minimally changes
/// proposed normalised actions so the predicted separation from the obstacle estimates and
/// the neighbours stays above a margin over a short look-ahead.
#[pyclass(module = "swarm_env._core", name = "Shield")]
struct PyShield {
    inner: SafetyShield,
    buf: Vec<f32>,
}

#[pymethods]
impl PyShield {
    #[new]
    fn new(config_json: &str, env: PyRef<'_, CoreEnv>) -> PyResult<Self> {
        let cfg = ShieldConfig::from_json(config_json).map_err(config_err)?;
        Ok(Self {
            inner: SafetyShield::new(cfg).map_err(config_err)?,
            buf: Vec::with_capacity(3 * env.inner.n_drones()),
        })
    }

    fn config_json(&self) -> String {
        self.inner.config().to_json()
    }

    /// Filters proposed actions (N, 3) float32 for the env's current state (GIL released).
    /// Returns (actions (N, 3) float32, intervened (N,) bool, infeasible (N,) bool).
    fn filter<'py>(
        &mut self,
        py: Python<'py>,
        env: &Bound<'py, CoreEnv>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<ShieldOut<'py>> {
        let env = env.borrow();
        let n = env.inner.n_drones();
        read_rows3(&actions, n, &mut self.buf)?;
        let (inner, core, buf) = (&mut self.inner, &env.inner, &self.buf);
        let out: Vec<f32> = py
            .detach(|| inner.filter(core, buf).map(|a| a.to_vec()))
            .map_err(shield_err)?;
        Ok((
            PyArray1::from_vec(py, out).reshape([n, 3])?.into_any(),
            PyArray1::from_slice(py, self.inner.intervened()),
            PyArray1::from_slice(py, self.inner.infeasible()),
        ))
    }

    /// Counters since construction: decisions, interventions, infeasible, solves,
    /// solver_failures, constraints, intervention_rate.
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        shield_stats_dict(py, &self.inner.stats())
    }

    fn reset_stats(&mut self) {
        self.inner.reset_stats();
    }
}

/// One shield per world of a `BatchEnv` (parallel over worlds, GIL released).
#[pyclass(module = "swarm_env._core", name = "BatchShield")]
struct PyBatchShield {
    inner: BatchShield,
    buf: Vec<f32>,
}

#[pymethods]
impl PyBatchShield {
    #[new]
    fn new(config_json: &str, batch: PyRef<'_, PyBatchEnv>) -> PyResult<Self> {
        let cfg = ShieldConfig::from_json(config_json).map_err(config_err)?;
        Ok(Self {
            inner: BatchShield::new(&cfg, &batch.inner).map_err(config_err)?,
            buf: Vec::with_capacity(3 * batch.inner.rows()),
        })
    }

    fn config_json(&self) -> String {
        self.inner.config().to_json()
    }

    /// Runs the worlds on rayon's pool (default for ≥ 4 worlds).
    fn set_parallel(&mut self, on: bool) {
        self.inner.set_parallel(on);
    }

    /// Filters proposed actions (rows, 3) float32 for the batch's current state.
    /// Returns (actions (rows, 3) float32, intervened (rows,) bool, infeasible (rows,) bool).
    fn filter<'py>(
        &mut self,
        py: Python<'py>,
        batch: &Bound<'py, PyBatchEnv>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<ShieldOut<'py>> {
        let b = batch.borrow();
        let rows = b.inner.rows();
        read_rows3(&actions, rows, &mut self.buf)?;
        let (inner, core, buf) = (&mut self.inner, &b.inner, &self.buf);
        let out: Vec<f32> = py
            .detach(|| inner.filter(core, buf).map(|a| a.to_vec()))
            .map_err(shield_err)?;
        Ok((
            PyArray1::from_vec(py, out).reshape([rows, 3])?.into_any(),
            PyArray1::from_slice(py, self.inner.intervened()),
            PyArray1::from_slice(py, self.inner.infeasible()),
        ))
    }

    /// Counters summed over the worlds (see `Shield.stats`).
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        shield_stats_dict(py, &self.inner.stats())
    }

    fn reset_stats(&mut self) {
        self.inner.reset_stats();
    }
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(validate_config, m)?)?;
    m.add_function(wrap_pyfunction!(quadrotor_preset_json, m)?)?;
    m.add_function(wrap_pyfunction!(quadrotor_rollout, m)?)?;
    m.add_function(wrap_pyfunction!(preset_config_json, m)?)?;
    m.add_class::<CoreEnv>()?;
    m.add_class::<PyExpert>()?;
    m.add_class::<PyBatchEnv>()?;
    m.add_class::<PyBatchExpert>()?;
    m.add_function(wrap_pyfunction!(validate_expert_config, m)?)?;
    m.add_function(wrap_pyfunction!(expert_preset_json, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate_expert, m)?)?;
    m.add_class::<PyShield>()?;
    m.add_class::<PyBatchShield>()?;
    m.add_function(wrap_pyfunction!(validate_shield_config, m)?)?;
    m.add_function(wrap_pyfunction!(shield_default_config_json, m)?)?;
    m.add_function(wrap_pyfunction!(bench_mpc_backends, m)?)?;
    m.add_function(wrap_pyfunction!(record_mpc_problems, m)?)?;
    Ok(())
}
