//! Who removes a run's iceoryx2 files, and when, as one rule.
//!
//! Every process of a run may be the last one out. The files of the clock's host belong
//! to the supervisor while it lives: it removes them once the clock and its agents are
//! gone. A clock with no supervisor (started by hand) or whose supervisor died, an
//! agent that outlived its clock, and a bridge or host process of any host try to
//! remove their files as they leave; the shell removes them only once no node of
//! that host is alive, so whichever leaves last removes them.

/// A process of a run, as it leaves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Leaving {
    /// The supervisor, at the end of the run or after a start that failed.
    Supervisor,
    /// The clock. `supervised`: started by `swarmrt run`; `supervisor_alive`: its
    /// supervisor is still its parent.
    Clock {
        supervised: bool,
        supervisor_alive: bool,
    },
    /// An agent of host `host`; `stopped`: the clock (through its tick) stopped it;
    /// `supervised`: the process that started it (`swarmrt run`, or `agent --ids`) is
    /// alive, and cleans up after it. An agent that ends otherwise (its clock is gone,
    /// it never found one, a signal to an agent started by hand) may be the last
    /// process of its host.
    Agent {
        host: u32,
        stopped: bool,
        supervised: bool,
    },
    /// A bridge, or the host process that starts several agents (`agent --ids`), of
    /// host `host`.
    HostProcess { host: u32 },
}

/// What a leaving process does about the run's files.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cleanup {
    /// Nothing: someone alive owns them.
    Leave,
    /// Remove every host's files of the run, once no node of the run is alive.
    Run,
    /// Remove host `host`'s files, once no node of that host is alive.
    Host(u32),
}

/// The rule.
pub fn cleanup(leaving: Leaving) -> Cleanup {
    match leaving {
        Leaving::Supervisor => Cleanup::Run,
        Leaving::Clock {
            supervised,
            supervisor_alive,
        } => {
            if supervised && supervisor_alive {
                Cleanup::Leave
            } else {
                Cleanup::Run
            }
        }
        // A stopped agent leaves them to whoever stopped it (the clock, its supervisor,
        // or its host's bridge); one that outlived its clock may be the last one out.
        Leaving::Agent {
            host,
            stopped,
            supervised,
        } => {
            if stopped || supervised {
                Cleanup::Leave
            } else {
                Cleanup::Host(host)
            }
        }
        Leaving::HostProcess { host } => Cleanup::Host(host),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_supervised_clock_leaves_the_files_to_its_supervisor() {
        let clock = |supervised, supervisor_alive| {
            cleanup(Leaving::Clock {
                supervised,
                supervisor_alive,
            })
        };
        assert_eq!(clock(true, true), Cleanup::Leave);
        assert_eq!(clock(true, false), Cleanup::Run, "its supervisor died");
        assert_eq!(clock(false, true), Cleanup::Run, "started by hand");
        assert_eq!(cleanup(Leaving::Supervisor), Cleanup::Run);
    }

    #[test]
    fn an_agent_cleans_its_host_when_nobody_else_will() {
        let agent = |host, stopped, supervised| {
            cleanup(Leaving::Agent {
                host,
                stopped,
                supervised,
            })
        };
        assert_eq!(agent(0, true, false), Cleanup::Leave);
        assert_eq!(
            agent(0, false, false),
            Cleanup::Host(0),
            "it outlived its clock"
        );
        assert_eq!(agent(2, true, false), Cleanup::Leave, "its bridge does it");
        assert_eq!(
            agent(2, false, false),
            Cleanup::Host(2),
            "a signal, or no run"
        );
        // A SIGTERM from a live supervisor: the supervisor cleans up once all are out.
        assert_eq!(agent(0, false, true), Cleanup::Leave);
        assert_eq!(cleanup(Leaving::HostProcess { host: 1 }), Cleanup::Host(1));
    }
}
