//! A bridge's claim on its host's agents, declared as a Zenoh liveliness token; what a
//! claim is and how its token reads are the protocol's
//! ([`swarmrt_protocol::bridge::claims`]).

pub use swarmrt_protocol::bridge::claims::*;

use crate::auth::HostKey;

/// Declares this bridge's claim; it lasts as long as the token is kept.
pub fn declare(
    session: &zenoh::Session,
    run: &str,
    claim: &Claim,
    key: &HostKey,
) -> swarmrt_runtime::Result<zenoh::liveliness::LivelinessToken> {
    use zenoh::Wait;
    session
        .liveliness()
        .declare_token(token_key(run, claim, key))
        .wait()
        .map_err(crate::link::zerr("liveliness token"))
}
