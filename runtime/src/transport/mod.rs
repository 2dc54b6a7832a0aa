//! iceoryx2 transport: one run's services, their limits, and cleanup.
//!
//! Topology: a star through the clock, because a full mesh of N² connections does not
//! scale to hundreds of agents:
//! - `state/<shard>`: every agent publishes its sample to its shard's service; only the
//!   clock subscribes (N connections in all, [`SHARD`] per service).
//! - `control`: the supervisor tells the clock of deaths, respawns and stops; one
//!   publisher.
//! - `tick`: the clock publishes one slice per step, the swarm snapshot (every agent's
//!   newest sample and roster flag), to N subscribers.
//! - the wake-up page beside the services ([`crate::transport::wake`]): one futex broadcast wakes
//!   the agents for a tick, and the last agent in wakes the clock. Nobody polls.
//! - `progress`: the clock reports to the supervisor.
//!
//! Every name and the iceoryx2 file prefix derive from the run name, so two runs never
//! see each other's services or files.

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;

use crate::error::{Error, Result};
use crate::wire::{WireControl, WireEntry, WireProgress, WireSample, WireSignal, WireTick};

mod cleanup;
mod names;
mod owner;
pub mod wake;

pub use cleanup::{
    any_node_alive, clean_all, cleanup_run, finish_host, finish_run, leave, leftover_files,
    leftover_files_in, node_alive, reap_dead_nodes,
};
pub use names::*;
pub use owner::{
    check_no_foreign_files, check_own_fd, euid, foreign_files, ipc_root, ipc_root_note, is_own,
    remove_fallback_root, user_name, IPC_DIR_VAR,
};

pub type Svc = ipc::Service;

/// A publisher of state samples (an agent's, or a bridge's on the clock's host).
pub type StatePublisher = Publisher<Svc, WireSample, ()>;

type Factory<T, H = ()> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, T, H>;

/// The supervisor's (and the clock host's bridge's) control messages to the clock.
fn open_control(node: &Node<Svc>, run: &str, nodes: usize) -> Result<Factory<WireControl>> {
    node.service_builder(&service_name(run, "control")?)
        .publish_subscribe::<WireControl>()
        .max_publishers(1)
        .max_subscribers(SPARE)
        .max_nodes(nodes)
        .subscriber_max_buffer_size(STATE_BUFFER)
        // A clock still starting gets what was said before it listened (a stop).
        .history_size(4)
        .open_or_create()
        .map_err(ipc("control service"))
}

/// The clock's ticks to every agent.
fn open_tick(node: &Node<Svc>, run: &str, sizes: Sizes) -> Result<Factory<[WireEntry], WireTick>> {
    node.service_builder(&service_name(run, "tick")?)
        .publish_subscribe::<[WireEntry]>()
        .user_header::<WireTick>()
        .max_publishers(SPARE)
        .max_subscribers(sizes.agents + SPARE)
        .max_nodes(sizes.agents + SPARE)
        .subscriber_max_buffer_size(2)
        // An agent keeps the ticks of its delay queue: the zero-copy delay queue.
        .subscriber_max_borrowed_samples(sizes.held_ticks.max(2))
        .history_size(0)
        .open_or_create()
        .map_err(ipc("tick service"))
}

/// The clock's progress, to the supervisor.
fn open_progress(node: &Node<Svc>, run: &str, nodes: usize) -> Result<Factory<WireProgress>> {
    node.service_builder(&service_name(run, "progress")?)
        .publish_subscribe::<WireProgress>()
        .max_publishers(SPARE)
        .max_subscribers(SPARE)
        .max_nodes(nodes)
        .subscriber_max_buffer_size(4)
        .open_or_create()
        .map_err(ipc("progress service"))
}

/// The control messages of the clock host's bridge (partitions, deaths on other
/// hosts): its own service, so each way to the clock has exactly one publisher.
fn open_bridge_control(node: &Node<Svc>, run: &str, agents: usize) -> Result<Factory<WireControl>> {
    node.service_builder(&service_name(run, "bridge-control")?)
        .publish_subscribe::<WireControl>()
        .max_publishers(1)
        .max_subscribers(SPARE)
        .max_nodes(agents + SPARE)
        .subscriber_max_buffer_size(STATE_BUFFER.max(agents.min(1024)))
        .history_size(0)
        .open_or_create()
        .map_err(ipc("bridge-control service"))
}

/// The other hosts' states, from the clock host's bridge: one publisher that sends a
/// whole host's states in a burst, so its queue holds several steps of every agent, and
/// a full queue makes the bridge wait instead of dropping a state (a lost state would
/// stall a lockstep run).
fn open_bridge_state(node: &Node<Svc>, run: &str, agents: usize) -> Result<Factory<WireSample>> {
    node.service_builder(&service_name(run, "bridge-state")?)
        .publish_subscribe::<WireSample>()
        .max_publishers(1)
        .max_subscribers(SPARE)
        .max_nodes(agents + SPARE)
        .subscriber_max_buffer_size(bridge_state_buffer(agents))
        .enable_safe_overflow(false)
        .history_size(0)
        .open_or_create()
        .map_err(ipc("bridge-state service"))
}

/// The clock's kills, freezes and thaws of agents on other hosts, to the bridge.
fn open_signal(node: &Node<Svc>, run: &str, agents: usize) -> Result<Factory<WireSignal>> {
    node.service_builder(&service_name(run, "signal")?)
        .publish_subscribe::<WireSignal>()
        .max_publishers(SPARE)
        .max_subscribers(SPARE)
        .max_nodes(agents + SPARE)
        .subscriber_max_buffer_size(STATE_BUFFER.max(agents.min(1024)))
        .history_size(0)
        .open_or_create()
        .map_err(ipc("signal service"))
}

/// A publisher of ticks (the clock's, or an agent host's bridge's).
pub type TickPublisher = Publisher<Svc, [WireEntry], WireTick>;

/// A publisher of control messages (the supervisor's, or a bridge's).
pub type ControlPublisher = Publisher<Svc, WireControl, ()>;

/// The subscribers of every state shard, read as one.
pub struct StateSubscribers {
    shards: Vec<Subscriber<Svc, WireSample, ()>>,
    /// The shard to look in first: the one the last state came from.
    next: std::cell::Cell<usize>,
}

impl StateSubscribers {
    /// The next state waiting in any shard (a copy: the sample goes back at once).
    pub fn receive(&self) -> Result<Option<swarmrt_protocol::StateSample>> {
        let n = self.shards.len();
        for _ in 0..n {
            let shard = &self.shards[self.next.get()];
            if let Some(sample) = shard.receive().map_err(ipc("receive state"))? {
                return Ok(Some(sample.0));
            }
            self.next.set((self.next.get() + 1) % n);
        }
        Ok(None)
    }
}

/// Map any iceoryx2 error into ours, with context.
pub fn ipc<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> Error + '_ {
    move |e| {
        let raw = format!("{e:?}");
        match plain_reason(&raw) {
            Some(why) => crate::error::InputError::Other(format!("{what}: {why}")).into(),
            None => Error::Ipc(format!("{what}: {raw}")),
        }
    }
}

/// What iceoryx2's errors that a user's own mistake causes mean, in the run's terms.
fn plain_reason(raw: &str) -> Option<&'static str> {
    if raw.contains("DoesNotSupportRequestedAmountOf") || raw.contains("IncompatibleTypes") {
        Some("the run's services were made for another swarm (another number of agents or another scenario): start this process with the run's scenario and flags")
    } else if raw.contains("ExceedsMaxSupportedPublishers")
        || raw.contains("ExceedsMaxSupportedSubscribers")
    {
        Some("every place on this service of the run is taken: a process of this kind (a second bridge of the same host?) is already running for it")
    } else if raw.contains("InsufficientMemory")
        || raw.contains("OutOfMemory")
        || raw.contains("NoSpace")
    {
        Some("/dev/shm has no room for the run's shared memory: free space there, or run fewer agents")
    } else {
        None
    }
}

/// How many samples per agent the clock's state subscriber buffers (a late agent may
/// publish several catch-up steps at once).
const STATE_BUFFER: usize = 16;

/// The clock's queue of the other hosts' states: four steps of every agent.
fn bridge_state_buffer(agents: usize) -> usize {
    (4 * agents).max(STATE_BUFFER)
}

/// Head-room for the supervisor and a hand-started extra process on every service.
const SPARE: usize = 4;

/// Agents per state service. An iceoryx2 `receive()` scans every publisher's connection
/// from the first, so draining one service of N publishers costs O(N²), a visible share
/// of the clock's step at N = 500 under perf. Shards of 32 keep the drain O(N).
pub const SHARD: usize = 32;

/// How many state services a run of `agents` has.
pub fn state_shards(agents: usize) -> usize {
    agents.div_ceil(SHARD).max(1)
}

/// What a run's services are sized for. Every process of a run must open them with the
/// same sizes (iceoryx2 refuses an open that asks for more than the creator allowed).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sizes {
    pub agents: usize,
    /// How many ticks each subscriber may hold at once: an agent keeps its delay queue's
    /// ticks borrowed (see [`swarmrt_protocol::held_ticks`]).
    pub held_ticks: usize,
}

impl Sizes {
    /// The sizes of a run of `scenario`.
    pub fn of(scenario: &swarmrt_scenario::Scenario) -> Self {
        Sizes {
            agents: scenario.agents,
            held_ticks: swarmrt_protocol::held_ticks(scenario.max_delay_steps()),
        }
    }

    /// `agents` subscribers that each hold two ticks at most (the bare baseline, tests).
    pub fn agents(agents: usize) -> Self {
        Sizes {
            agents,
            held_ticks: 2,
        }
    }
}

/// The ports every process of a run opens, sized from the agent count.
pub struct Services {
    run: String,
    sizes: Sizes,
    pub control: Factory<WireControl>,
    pub tick: Factory<[WireEntry], WireTick>,
    /// Wakes the agents for a tick, and the clock for their states (see [`crate::transport::wake`]).
    pub wake: crate::transport::wake::Wakeups,
    pub progress: Factory<WireProgress>,
    /// The other hosts' states, from the clock host's bridge to the clock.
    pub bridge_state: Factory<WireSample>,
    /// The clock host's bridge's control messages to the clock.
    pub bridge_control: Factory<WireControl>,
    /// The clock's kills, freezes and thaws of agents on other hosts, to the bridge.
    pub signal: Factory<WireSignal>,
}

impl Services {
    /// Opens (or creates) the run's services with limits for `sizes`.
    pub fn open(node: &Node<Svc>, run: &str, sizes: Sizes) -> Result<Self> {
        Self::open_in(node, run, 0, sizes)
    }

    /// [`Services::open`] in one host of the run (the node must be of that host).
    pub fn open_in(node: &Node<Svc>, run: &str, host: u32, sizes: Sizes) -> Result<Self> {
        let nodes = sizes.agents + SPARE;
        Ok(Services {
            run: run.to_string(),
            control: open_control(node, run, nodes)?,
            tick: open_tick(node, run, sizes)?,
            wake: crate::transport::wake::Wakeups::open_in(run, host)?,
            progress: open_progress(node, run, nodes)?,
            signal: open_signal(node, run, sizes.agents)?,
            bridge_control: open_bridge_control(node, run, sizes.agents)?,
            bridge_state: open_bridge_state(node, run, sizes.agents)?,
            sizes,
        })
    }

    /// The clock's subscriber of the other hosts' states.
    /// Whether any process publishes this host's ticks: the run's clock, or on another
    /// host its bridge. (A dead one counts until it is reaped: the tick silence that
    /// follows is noticed on its own.)
    pub fn has_ticker(&self) -> bool {
        use iceoryx2::service::port_factory::PortFactory;
        self.tick.dynamic_config().number_of_publishers() > 0
    }

    pub fn bridge_state_subscriber(
        &self,
        agents: usize,
    ) -> Result<Subscriber<Svc, WireSample, ()>> {
        self.bridge_state
            .subscriber_builder()
            .buffer_size(bridge_state_buffer(agents))
            .create()
            .map_err(ipc("bridge-state subscriber"))
    }

    /// The clock host's bridge's publisher of the other hosts' states: it waits when
    /// the clock's queue is full.
    pub fn bridge_state_publisher(&self) -> Result<Publisher<Svc, WireSample, ()>> {
        self.bridge_state
            .publisher_builder()
            .backpressure_strategy(iceoryx2::prelude::BackpressureStrategy::RetryUntilDelivered)
            .create()
            .map_err(ipc("bridge-state publisher"))
    }

    /// State shard `shard`'s service; opened on demand, as an agent needs only its own.
    fn state_shard(
        &self,
        node: &Node<Svc>,
        shard: usize,
    ) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, WireSample, ()>>
    {
        node.service_builder(&service_name(&self.run, &format!("state/{shard}"))?)
            .publish_subscribe::<WireSample>()
            .max_publishers(SHARD + SPARE)
            .max_subscribers(SPARE)
            .max_nodes(self.sizes.agents + SPARE)
            .subscriber_max_buffer_size(STATE_BUFFER)
            .history_size(0)
            .open_or_create()
            .map_err(ipc("state service"))
    }

    /// Agent `id`'s state publisher, on its shard.
    pub fn state_publisher(
        &self,
        node: &Node<Svc>,
        id: u32,
    ) -> Result<Publisher<Svc, WireSample, ()>> {
        self.state_shard(node, id as usize / SHARD)?
            .publisher_builder()
            .create()
            .map_err(ipc("state publisher"))
    }

    /// The clock's subscribers of every shard.
    pub fn state_subscribers(&self, node: &Node<Svc>) -> Result<StateSubscribers> {
        let shards = (0..state_shards(self.sizes.agents)).map(|s| {
            self.state_shard(node, s)?
                .subscriber_builder()
                .buffer_size(STATE_BUFFER)
                .create()
                .map_err(ipc("state subscriber"))
        });
        Ok(StateSubscribers {
            shards: shards.collect::<Result<_>>()?,
            next: std::cell::Cell::new(0),
        })
    }

    pub fn control_publisher(&self) -> Result<Publisher<Svc, WireControl, ()>> {
        self.control
            .publisher_builder()
            .create()
            .map_err(ipc("control publisher"))
    }

    pub fn control_subscriber(&self) -> Result<Subscriber<Svc, WireControl, ()>> {
        self.control
            .subscriber_builder()
            .buffer_size(STATE_BUFFER)
            .create()
            .map_err(ipc("control subscriber"))
    }

    /// The tick publisher. Its pool is iceoryx2's default: room for every subscriber to
    /// keep `held_ticks` ticks of its own, because a frozen or lagging agent keeps the
    /// ticks it had (a pool sized for agents in step ran out under three stalls). It is
    /// address space more than memory (it grows with N²): only the ticks in use are ever
    /// touched (the pool hands the most recently returned chunk out first).
    pub fn tick_publisher(&self, agents: usize) -> Result<TickPublisher> {
        self.tick
            .publisher_builder()
            .initial_max_slice_len(agents)
            .create()
            .map_err(ipc("tick publisher"))
    }

    pub fn tick_subscriber(&self) -> Result<Subscriber<Svc, [WireEntry], WireTick>> {
        self.tick
            .subscriber_builder()
            .buffer_size(2)
            .create()
            .map_err(ipc("tick subscriber"))
    }
}

/// Connects `ticks` to every tick subscriber there is now. iceoryx2 connects a
/// publisher to new subscribers at its next send otherwise: for tick 0 that is one
/// shared-memory open and map per agent on the clock's critical path, which made the
/// first step of a large run the slowest. Cheap when
/// nothing changed: a counter compare. Best effort: a connection that cannot be made
/// fails the next send, which reports it, as it did before.
pub fn connect_ticks(ticks: &TickPublisher) {
    let _ = ticks.update_connections();
}

pub use crate::os::{files_needed, raise_fd_limit};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_host_has_a_prefix_no_other_run_or_host_extends() {
        assert_eq!(file_prefix("a"), "iox2_swarmrt_a.");
        assert_eq!(file_prefix_in("a", 2), "iox2_swarmrt2_a.");
        let names = [
            ("a", 0),
            ("a_x", 0),
            ("a", 1),
            ("a", 12),
            ("1_a", 0),
            ("x", 2),
        ];
        for (run, d) in names {
            let p = file_prefix_in(run, d);
            assert_eq!(parse_file_name(&format!("{p}wake")), Some((run, d)), "{p}");
            // The node directory's last component names its run and host too.
            let dir = node_directory(&p);
            let last = dir.rsplit('/').next().unwrap_or_default();
            assert_eq!(parse_file_name(last), Some((run, d)), "{dir}");
            for (other, e) in names {
                if (other, e) != (run, d) {
                    assert!(!file_prefix_in(other, e).starts_with(&p), "{p} extends");
                }
            }
        }
        assert_eq!(
            parse_file_name("iox2_swarmrt0_a.x"),
            None,
            "host 0 has no digit"
        );
        assert_eq!(parse_file_name("iox2_other_a.x"), None);
    }
}
