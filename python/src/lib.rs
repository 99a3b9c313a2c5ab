//! `vfaug._vfaug`: the native half of the Python package `vfaug`.
//!
//! It exposes the task exactly as `vfaug eval` runs it: [`Env`] steps one
//! [`vfaug_worker::eval::EvalEpisode`] — the same initial state, re-placement and success test,
//! drawn from the same random streams — so episode `i` of seed `s` under a trigger is `vfaug eval
//! --seed s`'s episode `i` under that trigger, and the field or the scripted grasp stepped through
//! it succeeds exactly where `vfaug eval --model field|scripted` does. [`VecEnv`] steps a batch of
//! them in Rust threads with the GIL released. [`cell_json`] turns outcomes into the cell JSON of
//! `vfaug eval --json` (the same code, so the same k/n and Wilson fields). The Gymnasium classes
//! are thin Python on top (`python/python/vfaug/__init__.py`).

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use vfaug_protocol::layout::{ACTION_DIM, OBS_DIM};
use vfaug_protocol::{Action, Config, Observation};
use vfaug_worker::eval::{EvalEpisode, EvalOutcome, Expert, Perturbation, Trigger};
use vfaug_worker::sim::CubeLiftEnv;

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// The configuration from a TOML file, or the built-in one.
fn load_config(path: Option<&str>) -> PyResult<Config> {
    Config::load_or_default(path.map(std::path::Path::new)).map_err(value_error)
}

/// A trigger from its `vfaug eval` name (`t=30` or `30`, `pre-grasp`, `grasp`, `closing`), or
/// none (`None`: the cube is never re-placed).
fn trigger_of(cfg: &Config, name: Option<&str>) -> PyResult<Trigger> {
    let Some(name) = name else {
        // Past the horizon: never fires.
        return Ok(Trigger::Step(cfg.task.horizon));
    };
    let t = Trigger::parse(name).ok_or_else(|| {
        value_error(format!(
            "perturbation {name:?}: expected a step (t=30 or 30), pre-grasp, grasp or closing"
        ))
    })?;
    if let Trigger::Step(s) = t
        && s >= cfg.task.horizon
    {
        return Err(value_error(format!(
            "perturbation {name:?}: the step must be below the horizon ({})",
            cfg.task.horizon
        )));
    }
    Ok(t)
}

/// One environment: the task, the episode being run and, on demand, its expert.
struct Core {
    cfg: Config,
    env: CubeLiftEnv,
    /// Where the field plans its demonstration, so planning mid-episode leaves `env` alone.
    scratch: CubeLiftEnv,
    seed: u64,
    pert: Perturbation,
    ep: Option<EvalEpisode>,
    obs: Observation,
    field: Option<Expert>,
    scripted: Option<Expert>,
}

impl Core {
    fn new(cfg: Config, seed: u64, pert: Perturbation) -> Self {
        let env = CubeLiftEnv::new(&cfg.task);
        let scratch = CubeLiftEnv::new(&cfg.task);
        Self {
            cfg,
            env,
            scratch,
            seed,
            pert,
            ep: None,
            obs: Observation::default(),
            field: None,
            scripted: None,
        }
    }

    fn reset(&mut self, index: u64) {
        let mut ep = EvalEpisode::new(&self.cfg, self.seed, self.pert, index);
        ep.reset(&mut self.env);
        self.obs = ep.observe(&self.cfg, &mut self.env);
        self.ep = Some(ep);
        self.field = None;
        self.scripted = None;
    }

    fn episode(&self) -> PyResult<&EvalEpisode> {
        self.ep
            .as_ref()
            .ok_or_else(|| value_error("call reset() before step()"))
    }

    /// One control step; the observation after it already has the re-placement of the next
    /// step applied, as `vfaug eval`'s loop does before the controller acts.
    fn step(&mut self, a: &[f32]) -> PyResult<bool> {
        let a: &[f32; ACTION_DIM] = a.try_into().map_err(|_| {
            value_error(format!(
                "an action has {ACTION_DIM} floats, not {}",
                a.len()
            ))
        })?;
        let ep = self
            .ep
            .as_mut()
            .ok_or_else(|| value_error("call reset() before step()"))?;
        if ep.done() {
            return Err(value_error("the episode is over: call reset()"));
        }
        let done = ep.step(&mut self.env, &Action::from_array(a));
        self.obs = if done {
            self.env.observe()
        } else {
            ep.observe(&self.cfg, &mut self.env)
        };
        Ok(done)
    }

    fn expert_action(&mut self, kind: &str) -> PyResult<[f32; ACTION_DIM]> {
        let init = *self.episode()?.init();
        let slot = match kind {
            "field" => &mut self.field,
            "scripted" => &mut self.scripted,
            _ => {
                return Err(value_error(format!(
                    "expert {kind:?}: expected \"field\" or \"scripted\""
                )));
            }
        };
        if slot.is_none() {
            // Planned for the episode's initial state, as `vfaug eval --model field` does.
            *slot = Some(if kind == "field" {
                Expert::field(&self.cfg, &mut self.scratch, &init)
            } else {
                Expert::scripted()
            });
        }
        let expert = slot.as_mut().ok_or_else(|| value_error("no expert"))?;
        Ok(expert.act(&self.env, &self.obs).to_array())
    }

    fn outcome(&self) -> Option<EvalOutcome> {
        self.ep.as_ref().map(EvalEpisode::outcome)
    }
}

fn info_dict<'py>(py: Python<'py>, core: &Core) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    if let Some(ep) = &core.ep {
        let o = ep.outcome();
        d.set_item("step", ep.steps())?;
        d.set_item("success", o.success)?;
        d.set_item("fired", o.fired_at.is_some())?;
        d.set_item("fired_at", o.fired_at)?;
        d.set_item("perturbed", o.perturbed)?;
        // The phase the re-placement landed in ("finished": it has not happened).
        d.set_item("phase", o.phase.name())?;
    }
    Ok(d)
}

/// The task under `vfaug eval`'s re-placement protocol, one episode at a time.
#[pyclass(module = "vfaug._vfaug")]
struct Env {
    core: Core,
}

#[pymethods]
impl Env {
    /// `config`: a TOML file (default: the built-in configuration); `seed`: the run seed
    /// (default: the configuration's `run.seed`, as `vfaug eval`); `perturbation`: when the
    /// cube is re-placed (`"t=30"`, `"pre-grasp"`, `"grasp"`, `"closing"`, or `None`);
    /// `cube_distance`: re-place at this distance (m) instead of a fresh pose; `push`: push
    /// the end effector this far (m) too.
    #[new]
    #[pyo3(signature = (config=None, seed=None, perturbation=None, cube_distance=None, push=0.0))]
    fn new(
        config: Option<&str>,
        seed: Option<u64>,
        perturbation: Option<&str>,
        cube_distance: Option<f32>,
        push: f32,
    ) -> PyResult<Self> {
        let cfg = load_config(config)?;
        let trigger = trigger_of(&cfg, perturbation)?;
        if cube_distance.is_some_and(|d| !(d.is_finite() && d > 0.0)) {
            return Err(value_error(
                "cube_distance must be a positive number of metres",
            ));
        }
        if !(push.is_finite() && push >= 0.0) {
            return Err(value_error("push must be 0 or a positive number of metres"));
        }
        let seed = seed.unwrap_or(cfg.run.seed);
        let pert = Perturbation {
            trigger,
            cube_distance,
            push,
        };
        Ok(Self {
            core: Core::new(cfg, seed, pert),
        })
    }

    /// Starts episode `index` (`vfaug eval`'s episode of that index); returns the observation.
    fn reset<'py>(&mut self, py: Python<'py>, index: u64) -> Bound<'py, PyArray1<f32>> {
        self.core.reset(index);
        PyArray1::from_slice(py, &self.core.obs.to_array())
    }

    /// Applies an action; returns `(observation, success, done)`.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, bool, bool)> {
        let a = action.as_slice().map_err(value_error)?;
        let done = self.core.step(a)?;
        let success = self.core.outcome().is_some_and(|o| o.success);
        Ok((
            PyArray1::from_slice(py, &self.core.obs.to_array()),
            success,
            done,
        ))
    }

    /// The expert's action at the current state: `"field"` (the velocity field around a
    /// demonstration planned for this episode's initial state; vfaug's labeller) or
    /// `"scripted"`.
    #[pyo3(signature = (kind="field"))]
    fn expert_action<'py>(
        &mut self,
        py: Python<'py>,
        kind: &str,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let a = self.core.expert_action(kind)?;
        Ok(PyArray1::from_slice(py, &a))
    }

    /// The episode so far: step, success, fired, fired_at, perturbed (re-placed before the
    /// grasp: the episodes `vfaug eval` scores), phase.
    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        info_dict(py, &self.core)
    }

    /// The episode's outcome, for [`cell_json`] (`None` before the first reset).
    fn outcome(&self) -> Option<Outcome> {
        self.core.outcome().map(Outcome)
    }

    /// The control horizon (steps).
    #[getter]
    fn horizon(&self) -> u32 {
        self.core.cfg.task.horizon
    }

    /// The perturbation's name (`t=30`, `grasp`, ...).
    #[getter]
    fn perturbation(&self) -> String {
        self.core.pert.trigger.name()
    }

    /// The largest action per step: translation (m, each axis; the norm is clamped too), yaw
    /// (rad) and the gripper command (±1).
    #[getter]
    fn action_high(&self) -> Vec<f32> {
        action_high(&self.core.cfg)
    }
}

fn action_high(cfg: &Config) -> Vec<f32> {
    let w = &cfg.task.workspace;
    vec![
        w.max_step,
        w.max_step,
        w.max_step,
        w.max_yaw_step_deg.to_radians(),
        1.0,
    ]
}

/// An episode's outcome (opaque; see [`cell_json`]).
#[pyclass(module = "vfaug._vfaug", frozen, from_py_object)]
#[derive(Clone, Copy)]
struct Outcome(EvalOutcome);

#[pymethods]
impl Outcome {
    #[getter]
    fn success(&self) -> bool {
        self.0.success
    }
    #[getter]
    fn perturbed(&self) -> bool {
        self.0.perturbed
    }
    #[getter]
    fn phase(&self) -> &'static str {
        self.0.phase.name()
    }
    #[getter]
    fn fired_at(&self) -> Option<u32> {
        self.0.fired_at
    }
    #[getter]
    fn steps(&self) -> u32 {
        self.0.steps
    }
}

/// `f(k, core)` for every `(k, core)` of `work` on `threads` scoped threads, each taking the
/// next item when it is free (episodes differ in cost, so fixed chunks would leave a thread
/// idle); results in `work`'s order.
fn on_threads<R: Send>(
    threads: usize,
    work: Vec<(usize, &mut Core)>,
    f: &(impl Fn(usize, &mut Core) -> PyResult<R> + Sync),
) -> PyResult<Vec<R>> {
    let n = work.len();
    let queue = std::sync::Mutex::new(work.into_iter().enumerate());
    let next = || queue.lock().ok().and_then(|mut q| q.next());
    let drain = || {
        let mut out = Vec::new();
        while let Some((j, (k, core))) = next() {
            out.push((j, f(k, core)));
        }
        out
    };
    // The calling thread is one of the workers.
    let mut rows: Vec<(usize, PyResult<R>)> = std::thread::scope(|s| {
        let handles: Vec<_> = (1..threads.clamp(1, n.max(1)))
            .map(|_| s.spawn(drain))
            .collect();
        let mut rows = drain();
        for h in handles {
            rows.extend(
                h.join()
                    .unwrap_or_else(|_| vec![(0, Err(value_error("an environment panicked")))]),
            );
        }
        rows
    });
    rows.sort_by_key(|r| r.0);
    rows.into_iter().map(|r| r.1).collect()
}

/// A batch of environments stepped together in Rust threads, the GIL released.
#[pyclass(module = "vfaug._vfaug")]
struct VecEnv {
    cores: Vec<Core>,
    threads: usize,
}

impl VecEnv {
    /// `f(k, env k)` for every environment, in the environments' order, on `threads` scoped
    /// threads with the GIL released.
    fn each<R: Send>(
        &mut self,
        py: Python<'_>,
        f: impl Fn(usize, &mut Core) -> PyResult<R> + Sync,
    ) -> PyResult<Vec<R>> {
        let threads = self.threads;
        let work: Vec<(usize, &mut Core)> = self.cores.iter_mut().enumerate().collect();
        py.detach(|| on_threads(threads, work, &f))
    }

    /// (observations, success, done) after a step.
    #[allow(clippy::type_complexity)]
    fn stepped<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyArray2<f32>>, Vec<bool>, Vec<bool>)> {
        let success = self
            .cores
            .iter()
            .map(|c| c.outcome().is_some_and(|o| o.success))
            .collect();
        let done = self
            .cores
            .iter()
            .map(|c| c.ep.as_ref().is_none_or(EvalEpisode::done))
            .collect();
        Ok((self.observations(py)?, success, done))
    }

    fn observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let flat: Vec<f32> = self.cores.iter().flat_map(|c| c.obs.to_array()).collect();
        PyArray1::from_vec(py, flat)
            .reshape([self.cores.len(), OBS_DIM])
            .map_err(value_error)
    }
}

#[pymethods]
impl VecEnv {
    /// `n` environments with [`Env`]'s options; `threads`: how many step them (default: the
    /// cores, at most `n`).
    #[new]
    #[pyo3(signature = (n, config=None, seed=None, perturbation=None, threads=None))]
    fn new(
        n: usize,
        config: Option<&str>,
        seed: Option<u64>,
        perturbation: Option<&str>,
        threads: Option<usize>,
    ) -> PyResult<Self> {
        if n == 0 {
            return Err(value_error("n must be at least 1"));
        }
        let cfg = load_config(config)?;
        let trigger = trigger_of(&cfg, perturbation)?;
        let seed = seed.unwrap_or(cfg.run.seed);
        let cores = (0..n)
            .map(|_| Core::new(cfg.clone(), seed, Perturbation::on(trigger)))
            .collect();
        let cpus = vfaug_coordinator::util::cpu::cores();
        Ok(Self {
            cores,
            threads: threads.unwrap_or(cpus).clamp(1, n),
        })
    }

    /// Starts episode `indices[k]` in environment k; returns the observations `[n, 17]`.
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        indices: Vec<u64>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        if indices.len() != self.cores.len() {
            return Err(value_error(format!(
                "{} indices for {} environments",
                indices.len(),
                self.cores.len()
            )));
        }
        self.each(py, |k, c| {
            c.reset(indices[k]);
            Ok(())
        })?;
        self.observations(py)
    }

    /// Starts episode `indices[j]` in environment `envs[j]` (the others go on); returns those
    /// environments' observations `[len(envs), 17]`.
    fn reset_some<'py>(
        &mut self,
        py: Python<'py>,
        envs: Vec<usize>,
        indices: Vec<u64>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let n = self.cores.len();
        if envs.len() != indices.len() {
            return Err(value_error(format!(
                "{} environments but {} indices",
                envs.len(),
                indices.len()
            )));
        }
        if let Some(k) = envs.iter().find(|&&k| k >= n) {
            return Err(value_error(format!("environment {k}: there are {n}")));
        }
        // A reset rebuilds the world (a few control steps' worth of work): in parallel too, or
        // the threads would wait on the restarts of a batch.
        let mut want = vec![None; n];
        for (&k, &i) in envs.iter().zip(&indices) {
            want[k] = Some(i);
        }
        let threads = self.threads;
        let work: Vec<(usize, &mut Core)> = self
            .cores
            .iter_mut()
            .enumerate()
            .filter(|(k, _)| want[*k].is_some())
            .collect();
        let reset = |k: usize, c: &mut Core| {
            if let Some(i) = want[k] {
                c.reset(i);
            }
            Ok(())
        };
        py.detach(|| on_threads(threads, work, &reset))?;
        let mut flat = Vec::with_capacity(envs.len() * OBS_DIM);
        for &k in &envs {
            flat.extend_from_slice(&self.cores[k].obs.to_array());
        }
        PyArray1::from_vec(py, flat)
            .reshape([envs.len(), OBS_DIM])
            .map_err(value_error)
    }

    /// Steps every environment whose episode is not over with its row of `actions` `[n, 5]`;
    /// returns `(observations [n, 17], success [n], done [n])`. A finished environment stays
    /// as it is until it is reset.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<(Bound<'py, PyArray2<f32>>, Vec<bool>, Vec<bool>)> {
        let n = self.cores.len();
        if actions.as_array().shape() != [n, ACTION_DIM] {
            return Err(value_error(format!(
                "actions of shape {:?}, expected [{n}, {ACTION_DIM}]",
                actions.as_array().shape()
            )));
        }
        let a = actions.as_slice().map_err(value_error)?.to_vec();
        self.each(py, |k, c| {
            if c.ep.as_ref().is_some_and(|e| !e.done()) {
                c.step(&a[k * ACTION_DIM..(k + 1) * ACTION_DIM])?;
            }
            Ok(())
        })?;
        self.stepped(py)
    }

    /// [`Self::step`] with every environment's expert action (`"field"` or `"scripted"`):
    /// acting and stepping in one pass of the threads.
    #[allow(clippy::type_complexity)]
    #[pyo3(signature = (kind="field"))]
    fn step_expert<'py>(
        &mut self,
        py: Python<'py>,
        kind: &str,
    ) -> PyResult<(Bound<'py, PyArray2<f32>>, Vec<bool>, Vec<bool>)> {
        self.each(py, |_, c| {
            if c.ep.as_ref().is_some_and(|e| !e.done()) {
                let a = c.expert_action(kind)?;
                c.step(&a)?;
            }
            Ok(())
        })?;
        self.stepped(py)
    }

    /// Environment k's expert action (see [`Env::expert_action`]) for every k: `[n, 5]`.
    #[pyo3(signature = (kind="field"))]
    fn expert_actions<'py>(
        &mut self,
        py: Python<'py>,
        kind: &str,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let rows = self.each(py, |_, c| c.expert_action(kind))?;
        let mut flat = Vec::with_capacity(rows.len() * ACTION_DIM);
        for r in rows {
            flat.extend_from_slice(&r);
        }
        PyArray1::from_vec(py, flat)
            .reshape([self.cores.len(), ACTION_DIM])
            .map_err(value_error)
    }

    /// Environment k's [`Env::info`] for every k.
    fn infos<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.cores.iter().map(|c| info_dict(py, c)).collect()
    }

    /// Environment k's outcome for every k.
    fn outcomes(&self) -> Vec<Option<Outcome>> {
        self.cores
            .iter()
            .map(|c| c.outcome().map(Outcome))
            .collect()
    }

    /// How many environments.
    fn __len__(&self) -> usize {
        self.cores.len()
    }

    /// See [`Env::horizon`].
    #[getter]
    fn horizon(&self) -> u32 {
        self.cores[0].cfg.task.horizon
    }

    /// See [`Env::action_high`].
    #[getter]
    fn action_high(&self) -> Vec<f32> {
        action_high(&self.cores[0].cfg)
    }
}

/// The JSON of one `vfaug eval --json` cell (under `steps`) for `outcomes` of episodes under
/// `perturbation` with `horizon` control steps: the same code, so the same fields (episodes,
/// successes, Wilson bounds, the really-perturbed counts, phases, steps left).
#[pyfunction]
fn cell_json(perturbation: &str, outcomes: Vec<Outcome>, horizon: u32) -> PyResult<String> {
    let trigger = Trigger::parse(perturbation)
        .ok_or_else(|| value_error(format!("perturbation {perturbation:?}: unknown")))?;
    let mut cell = vfaug_coordinator::train::eval::Cell::new(trigger);
    cell.horizon = horizon;
    for o in &outcomes {
        cell.add(&o.0);
    }
    Ok(cell.json().to_string())
}

/// `vfaug eval --model DIR --json`'s cells (one JSON string a perturbation) for the checkpoint
/// in `model`, a directory `vfaug train` wrote: the episodes run here, through the code
/// `vfaug eval` runs (`job::Cache::controller`, `eval::eval_episode`, `Cell`), on `threads`
/// threads with the GIL released, each taking the next episode index when it is free; an
/// episode's outcome depends on its index only, so the cells equal `vfaug eval`'s.
#[pyfunction]
#[pyo3(signature = (model, perturbations, episodes, config=None, run_seed=None, threads=None))]
fn evaluate_model(
    py: Python<'_>,
    model: &str,
    perturbations: Vec<String>,
    episodes: u64,
    config: Option<&str>,
    run_seed: Option<u64>,
    threads: Option<usize>,
) -> PyResult<Vec<String>> {
    if episodes == 0 {
        return Err(value_error("episodes must be at least 1"));
    }
    let cfg = load_config(config)?;
    let seed = run_seed.unwrap_or(cfg.run.seed);
    // Checked once here, with the reason (a missing directory, another layout), not per thread.
    let spec = vfaug_coordinator::train::eval::controller_of(model).map_err(value_error)?;
    let triggers = perturbations
        .iter()
        .map(|p| trigger_of(&cfg, Some(p)))
        .collect::<PyResult<Vec<_>>>()?;
    let threads = threads
        .unwrap_or_else(vfaug_coordinator::util::cpu::cores)
        .clamp(1, episodes as usize);
    let run = |trigger: Trigger| -> PyResult<String> {
        let pert = Perturbation::on(trigger);
        let next = std::sync::atomic::AtomicU64::new(0);
        let drain = || -> PyResult<Vec<(u64, EvalOutcome)>> {
            let mut cache = vfaug_worker::job::Cache::default();
            let ctrl = cache.controller(&spec).map_err(value_error)?;
            let mut env = CubeLiftEnv::new(&cfg.task);
            let mut out = Vec::new();
            loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                if i >= episodes {
                    return Ok(out);
                }
                out.push((
                    i,
                    vfaug_worker::eval::eval_episode(&cfg, &mut env, &ctrl, seed, &pert, i),
                ));
            }
        };
        let mut rows = std::thread::scope(|s| -> PyResult<Vec<(u64, EvalOutcome)>> {
            let handles: Vec<_> = (1..threads).map(|_| s.spawn(drain)).collect();
            let mut rows = drain()?;
            for h in handles {
                rows.extend(
                    h.join()
                        .map_err(|_| value_error("an evaluation thread panicked"))??,
                );
            }
            Ok(rows)
        })?;
        rows.sort_by_key(|r| r.0);
        let mut cell = vfaug_coordinator::train::eval::Cell::new(trigger);
        cell.horizon = cfg.task.horizon;
        for (_, o) in &rows {
            cell.add(o);
        }
        Ok(cell.json().to_string())
    };
    py.detach(|| triggers.iter().map(|&t| run(t)).collect())
}

/// A field of a flat vector: `(name, offset, length)`.
type NamedSlice = (String, usize, usize);

/// Names of the observation's and the action's fields with their slices: `(name, offset,
/// length)`, in order.
#[pyfunction]
fn layout() -> (Vec<NamedSlice>, Vec<NamedSlice>) {
    let f = |fields: &[(&str, usize, usize)]| {
        fields
            .iter()
            .map(|&(n, o, l)| (n.to_string(), o, l))
            .collect()
    };
    (f(&Observation::FIELDS), f(&Action::FIELDS))
}

#[pymodule]
fn _vfaug(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Env>()?;
    m.add_class::<VecEnv>()?;
    m.add_class::<Outcome>()?;
    m.add_function(wrap_pyfunction!(cell_json, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate_model, m)?)?;
    m.add_function(wrap_pyfunction!(layout, m)?)?;
    m.add("OBS_DIM", OBS_DIM)?;
    m.add("ACTION_DIM", ACTION_DIM)?;
    m.add("LAYOUT_VERSION", vfaug_protocol::layout::LAYOUT_VERSION)?;
    Ok(())
}
