//! One agent's Python law as a [`Controller`]: every step, what the agent perceives is
//! written into arrays made once, and the law's `control(me, others)` is called once.
//!
//! No array is made per step or per neighbour: the law gets views of the first m rows
//! of buffers this agent owns (made anew only when the roster grows past them, or
//! when m changes). The law must copy what it keeps past its call.

use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PySlice;
use pyo3::{intern, Py, PyAny};
use swarmrt_agents::{AgentParams, Controller, DVec3, Neighbors, Perception};

/// The arrays one agent's law is handed, and the views of their first `m` rows.
struct Buffers {
    cap: usize,
    /// The rows the views show now.
    m: Option<usize>,
    id: Py<PyArray1<i64>>,
    p: Py<PyArray2<f64>>,
    v: Py<PyArray2<f64>>,
    u: Py<PyArray2<f64>>,
    p_true: Py<PyArray2<f64>>,
    age: Py<PyArray1<f64>>,
}

impl Buffers {
    fn new(py: Python<'_>, cap: usize) -> Self {
        let rows = || PyArray2::<f64>::zeros(py, [cap, 3], false).unbind();
        Buffers {
            cap,
            m: None,
            id: PyArray1::<i64>::zeros(py, cap, false).unbind(),
            p: rows(),
            v: rows(),
            u: rows(),
            p_true: rows(),
            age: PyArray1::<f64>::zeros(py, cap, false).unbind(),
        }
    }
}

/// Agent `agent`'s law: its instance, and what its calls are handed.
pub struct PyLaw {
    name: String,
    instance: Option<Py<PyAny>>,
    me: Py<PyAny>,
    others: Py<PyAny>,
    own: [Py<PyArray1<f64>>; 3],
    buffers: Option<Buffers>,
    /// Why the law failed, until [`Controller::law_error`] takes it.
    failed: Option<String>,
    /// A failure is reported once; the agent is gone after it.
    done: bool,
    /// The [params] `me.params` holds (they are the same over a run).
    params: Option<AgentParams>,
    loader: Py<PyModule>,
}

impl PyLaw {
    /// `instance`: the law's object for this agent, or the error its making raised
    /// (reported at the first call, as a law error).
    pub fn new(
        py: Python<'_>,
        name: &str,
        loader: &Bound<'_, PyModule>,
        instance: Result<Py<PyAny>, String>,
        (me, others): (Py<PyAny>, Py<PyAny>),
    ) -> Self {
        let own = || PyArray1::<f64>::zeros(py, 3, false).unbind();
        let (instance, failed) = match instance {
            Ok(i) => (Some(i), None),
            Err(e) => (None, Some(e)),
        };
        PyLaw {
            name: name.to_string(),
            instance,
            me,
            others,
            own: [own(), own(), own()],
            buffers: None,
            failed,
            done: false,
            params: None,
            loader: loader.clone().unbind(),
        }
    }

    fn call(
        &mut self,
        py: Python<'_>,
        params: &AgentParams,
        view: &Perception<'_>,
    ) -> PyResult<Result<DVec3, String>> {
        let me = self.me.bind(py);
        if self.params != Some(*params) {
            self.params = Some(*params);
            let p = params;
            let neighbors = match view.neighbors {
                Neighbors::Perceived => "perceived",
                Neighbors::True => "true",
            };
            let values = (
                me, view.dt, neighbors, p.r, p.delta, p.theta, p.t_ph, p.tau, p.v_max, p.u_max,
            );
            self.loader
                .bind(py)
                .call_method1(intern!(py, "set_params"), values)?;
        }
        me.setattr(intern!(py, "step"), view.step)?;
        me.setattr(intern!(py, "t"), view.t)?;
        let own = [view.p, view.v, view.p_true];
        for (array, value) in self.own.iter().zip(own) {
            // SAFETY: our own contiguous array of 3, which no other thread writes (the
            // GIL is held) and which the law only sees during its call.
            unsafe { array.bind(py).as_slice_mut()? }.copy_from_slice(&value.to_array());
        }
        if self.buffers.is_none() {
            let attrs = [intern!(py, "p"), intern!(py, "v"), intern!(py, "p_true")];
            for (name, array) in attrs.into_iter().zip(&self.own) {
                me.setattr(name, array.bind(py))?;
            }
        }
        self.fill(py, view)?;
        let Some(instance) = &self.instance else {
            return Ok(Err("the law has no instance".into()));
        };
        let u = instance.bind(py).call_method1(
            intern!(py, "control"),
            (self.me.bind(py), self.others.bind(py)),
        )?;
        Ok(control_of(&u))
    }

    /// Writes the others into the buffers, and points the views at their first m rows.
    fn fill<'py>(&mut self, py: Python<'py>, view: &Perception<'_>) -> PyResult<()> {
        let m = view.others.len();
        if self.buffers.as_ref().is_none_or(|b| b.cap < m) {
            let cap = m.max(self.buffers.as_ref().map_or(0, |b| 2 * b.cap)).max(1);
            self.buffers = Some(Buffers::new(py, cap));
        }
        let Some(b) = self.buffers.as_mut() else {
            return Ok(());
        };
        {
            // SAFETY: arrays this agent made and owns, contiguous, written with the GIL
            // held and read by the law only during its call.
            let (id, age) = unsafe {
                (
                    b.id.bind(py).as_slice_mut()?,
                    b.age.bind(py).as_slice_mut()?,
                )
            };
            let (p, v, u, p_true) = unsafe {
                (
                    b.p.bind(py).as_slice_mut()?,
                    b.v.bind(py).as_slice_mut()?,
                    b.u.bind(py).as_slice_mut()?,
                    b.p_true.bind(py).as_slice_mut()?,
                )
            };
            for (k, o) in view.others.iter().enumerate() {
                id[k] = i64::from(o.id);
                age[k] = f64::from(o.age) * view.dt;
                p[3 * k..3 * k + 3].copy_from_slice(&o.p.to_array());
                v[3 * k..3 * k + 3].copy_from_slice(&o.v.to_array());
                u[3 * k..3 * k + 3].copy_from_slice(&o.u.to_array());
                p_true[3 * k..3 * k + 3].copy_from_slice(&o.p_true.to_array());
            }
        }
        if b.m != Some(m) {
            b.m = Some(m);
            let rows = PySlice::new(py, 0, m as isize, 1);
            let others = self.others.bind(py);
            let head = |a: &Bound<'py, PyAny>| a.get_item(&rows);
            others.setattr(intern!(py, "id"), head(b.id.bind(py).as_any())?)?;
            others.setattr(intern!(py, "p"), head(b.p.bind(py).as_any())?)?;
            others.setattr(intern!(py, "v"), head(b.v.bind(py).as_any())?)?;
            others.setattr(intern!(py, "u"), head(b.u.bind(py).as_any())?)?;
            others.setattr(intern!(py, "p_true"), head(b.p_true.bind(py).as_any())?)?;
            others.setattr(intern!(py, "age"), head(b.age.bind(py).as_any())?)?;
        }
        Ok(())
    }
}

/// The control a law returned, or why it is none: three finite floats.
fn control_of(u: &Bound<'_, PyAny>) -> Result<DVec3, String> {
    let bad = |why: &str| {
        let shown = u.repr().map_or_else(|_| "?".to_string(), |r| r.to_string());
        let shown: String = shown.chars().take(80).collect();
        format!("control returned {shown}: {why}")
    };
    let xyz: [f64; 3] = u
        .extract()
        .map_err(|_| bad("expected three floats (a tuple, a list or a numpy array of 3)"))?;
    if !xyz.iter().all(|c| c.is_finite()) {
        return Err(bad("expected three finite floats"));
    }
    Ok(DVec3::from_array(xyz))
}

impl Controller for PyLaw {
    fn name(&self) -> &str {
        &self.name
    }

    fn control(&mut self, params: &AgentParams, view: &Perception<'_>) -> DVec3 {
        if self.done || self.failed.is_some() {
            return DVec3::ZERO;
        }
        let outcome = Python::attach(|py| match self.call(py, params, view) {
            Ok(result) => result,
            Err(e) => Err(traceback(py, self.loader.bind(py), &e)),
        });
        outcome.unwrap_or_else(|e| {
            self.failed = Some(e);
            DVec3::ZERO
        })
    }

    fn law_error(&mut self) -> Option<String> {
        let e = self.failed.take()?;
        self.done = true;
        Some(e)
    }
}

/// The traceback of `e`, as Python prints it.
pub fn traceback(py: Python<'_>, loader: &Bound<'_, PyModule>, e: &PyErr) -> String {
    loader
        .call_method1(intern!(py, "format_error"), (e.value(py), e.traceback(py)))
        .and_then(|t| t.extract::<String>())
        .unwrap_or_else(|_| e.to_string())
}
