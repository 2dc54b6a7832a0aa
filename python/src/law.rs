//! A law file, loaded: the interpreter started, the file imported and its class
//! checked (src/loader.py does the checking), and a [`ControllerFactory`] that makes
//! one [`PyLaw`] per agent.

use std::ffi::CString;
use std::path::Path;

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyModule};
use pyo3::{intern, Py, PyAny};
use swarmrt_agents::{ControllerFactory, ControllerParams, ParamSpec};

use crate::pylaw::{traceback, PyLaw};

/// The environment variable that hands the law (`FILE.py` or `FILE.py:CLASS`, the file
/// absolute) to the processes of a run.
pub const LAW_VAR: &str = "SWARMRT_PY_LAW";

/// Why a law file cannot run: one line, with the file and line where there is one.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct LawError(pub String);

/// A loaded law.
pub struct Law {
    /// What `--law` named, the file made absolute: how the run's processes find it.
    pub spec: String,
    name: String,
    specs: Vec<ParamSpec>,
    reads: Option<Vec<&'static str>>,
    loader: Py<PyModule>,
    /// The loader's description of the law (its class, name, parameters).
    law: Py<PyAny>,
}

/// Threads a numerical library would start at import: one agent is one thread, and a
/// zygote can fork only while it has one.
const ONE_THREAD: [&str; 4] = [
    "OPENBLAS_NUM_THREADS",
    "OMP_NUM_THREADS",
    "MKL_NUM_THREADS",
    "NUMEXPR_NUM_THREADS",
];

impl Law {
    /// Loads the law `spec` names: `FILE.py`, or `FILE.py:CLASS` when the file has more
    /// than one class with a `control` method.
    pub fn load(spec: &str) -> Result<Law, LawError> {
        let (file, class) = match spec.rsplit_once(':') {
            Some((f, c)) if f.ends_with(".py") => (f, c),
            _ => (spec, ""),
        };
        let file = std::path::absolute(Path::new(file))
            .map_err(|e| LawError(format!("--law {file}: {e}")))?;
        for var in ONE_THREAD {
            if std::env::var_os(var).is_none() {
                // SAFETY: before the interpreter or any other thread starts.
                unsafe { std::env::set_var(var, "1") };
            }
        }
        Python::attach(|py| {
            let loader = loader(py)?;
            need_numpy(py)?;
            let law = loader
                .call_method1(intern!(py, "load"), (file.display().to_string(), class))
                .map_err(|e| load_error(py, &loader, &e))?;
            let get = |key: &str| law.get_item(key);
            let describe = |e: PyErr| LawError(format!("{}: {e}", file.display()));
            let name: String = get("name").and_then(|n| n.extract()).map_err(describe)?;
            let specs: Vec<(String, f64, f64, f64, String)> =
                get("params").and_then(|p| p.extract()).map_err(describe)?;
            let reads: Option<Vec<String>> =
                get("reads").and_then(|r| r.extract()).map_err(describe)?;
            let spec = if class.is_empty() {
                file.display().to_string()
            } else {
                format!("{}:{class}", file.display())
            };
            Ok(Law {
                spec,
                name,
                specs: specs.into_iter().map(param_spec).collect(),
                reads: reads.map(|r| r.into_iter().map(leak).collect()),
                loader: loader.unbind(),
                law: law.unbind(),
            })
        })
    }

    /// The factory of this law: agent `id`'s [`PyLaw`], with its parameters.
    pub fn factory(&self) -> ControllerFactory {
        let (name, loader, law) = Python::attach(|py| {
            (
                self.name.clone(),
                self.loader.clone_ref(py),
                self.law.clone_ref(py),
            )
        });
        let factory = ControllerFactory::with_params(&self.specs, move |id, params| {
            Python::attach(|py| {
                Box::new(make(py, &name, loader.bind(py), law.bind(py), id, params))
            })
        })
        // One interpreter, one lock: more threads would only wait on each other.
        .serial();
        match &self.reads {
            Some(r) => factory.reads(r),
            None => factory,
        }
    }
}

/// Agent `id`'s law: its instance, or the error making it raised, for its first call.
fn make(
    py: Python<'_>,
    name: &str,
    loader: &Bound<'_, PyModule>,
    law: &Bound<'_, PyAny>,
    id: u32,
    params: &ControllerParams,
) -> PyLaw {
    let values = PyDict::new(py);
    let instance = params
        .iter()
        .try_for_each(|(k, v)| values.set_item(k, v))
        .and_then(|()| loader.call_method1(intern!(py, "make"), (law, id, values)))
        .map(Bound::unbind)
        .map_err(|e| traceback(py, loader, &e));
    let views = loader
        .call_method1(intern!(py, "new_views"), (id,))
        .and_then(|v| v.extract::<(Py<PyAny>, Py<PyAny>)>());
    match views {
        Ok(views) => PyLaw::new(py, name, loader, instance, views),
        Err(e) => {
            let failed = Err(traceback(py, loader, &e));
            let none = || py.None();
            PyLaw::new(py, name, loader, failed, (none(), none()))
        }
    }
}

/// The loader module (src/loader.py), made once per process.
fn loader(py: Python<'_>) -> Result<Bound<'_, PyModule>, LawError> {
    let code = CString::new(include_str!("loader.py")).unwrap_or_default();
    let module = PyModule::from_code(py, &code, c"swarmrt_loader.py", c"swarmrt_loader")
        .map_err(|e| LawError(format!("swarmrt-py's loader failed: {e}")))?;
    honour_virtual_env(py);
    Ok(module)
}

/// swarmrt-py hands a law its state and its neighbours as numpy arrays, whether or not
/// the law imports numpy itself: without it, no law can run.
fn need_numpy(py: Python<'_>) -> Result<(), LawError> {
    match py.import("numpy") {
        Ok(_) => Ok(()),
        Err(e) => Err(LawError(format!(
            "swarmrt-py needs numpy, and importing it raised {}{}",
            e.value(py)
                .repr()
                .map_or_else(|_| e.to_string(), |r| r.to_string()),
            interpreter(py)
        ))),
    }
}

/// An embedded interpreter does not look at `VIRTUAL_ENV` as `python3` started from a
/// virtual environment would: add its packages.
fn honour_virtual_env(py: Python<'_>) {
    let Some(venv) = std::env::var_os("VIRTUAL_ENV") else {
        return;
    };
    let version = py.version_info();
    let dir = Path::new(&venv)
        .join("lib")
        .join(format!("python{}.{}", version.major, version.minor))
        .join("site-packages");
    if let Ok(site) = py.import("site") {
        let _ = site.call_method1("addsitedir", (dir.display().to_string(),));
    }
}

/// A load that failed: the loader's own one line, or a traceback's last line with the
/// interpreter that was used (an import that fails is most often the wrong one).
fn load_error(py: Python<'_>, loader: &Bound<'_, PyModule>, e: &PyErr) -> LawError {
    let own = loader
        .getattr("LawError")
        .is_ok_and(|t| e.get_type(py).is(&t));
    let text = e.value(py).to_string();
    if own {
        let used = if text.contains("ModuleNotFoundError") {
            interpreter(py)
        } else {
            String::new()
        };
        return LawError(format!("{text}{used}"));
    }
    LawError(format!("loading the law failed: {e}{}", interpreter(py)))
}

/// " (the embedded Python 3.11.7 at /usr, …)": which interpreter, and where.
fn interpreter(py: Python<'_>) -> String {
    let sys = py.import("sys").ok();
    let get = |name: &str| {
        sys.as_ref()
            .and_then(|s| s.getattr(name).ok())
            .map(|v| v.to_string())
            .unwrap_or_default()
    };
    let version = get("version");
    let version = version.split_whitespace().next().unwrap_or("?");
    format!(
        " (the embedded Python {version} at {}; install the module for it with `{}/bin/python3 -m pip install …`, or set VIRTUAL_ENV)",
        get("prefix"),
        get("prefix")
    )
}

fn param_spec((name, default, min, max, about): (String, f64, f64, f64, String)) -> ParamSpec {
    ParamSpec {
        name: leak(name),
        default,
        min,
        max,
        about: leak(about),
    }
}

/// A law's names live as long as the process: [`ParamSpec`] holds `&'static str`s,
/// made for laws compiled in.
fn leak(s: String) -> &'static str {
    Box::leak(s.into_boxed_str())
}
