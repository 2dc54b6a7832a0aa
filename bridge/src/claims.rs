//! Which host has which agents: each bridge claims its host's ids with a Zenoh
//! liveliness token, `swarmrt/<run>/bridge/<host>/<first>/<end>`, that lives as long
//! as the bridge. The token's end is what tells the clock host a host was cut off.

use std::ops::Range;

/// One bridge's claim.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Claim {
    pub host: u32,
    pub ids: Range<usize>,
}

/// The token key of a claim.
pub fn token_key(run: &str, claim: &Claim) -> String {
    format!(
        "swarmrt/{run}/bridge/{}/{}/{}",
        claim.host, claim.ids.start, claim.ids.end
    )
}

/// Declares this bridge's claim; it lasts as long as the token is kept.
pub fn declare(
    session: &zenoh::Session,
    run: &str,
    claim: &Claim,
) -> swarmrt_runtime::Result<zenoh::liveliness::LivelinessToken> {
    use zenoh::Wait;
    session
        .liveliness()
        .declare_token(token_key(run, claim))
        .wait()
        .map_err(crate::link::zerr("liveliness token"))
}

/// Every bridge token of the run.
pub fn tokens(run: &str) -> String {
    format!("swarmrt/{run}/bridge/**")
}

/// The claim a token key makes, if it is one.
pub fn parse(run: &str, key: &str) -> Option<Claim> {
    let rest = key.strip_prefix(&format!("swarmrt/{run}/bridge/"))?;
    let f: Vec<&str> = rest.split('/').collect();
    match f[..] {
        [h, a, b] => Some(Claim {
            host: h.parse().ok()?,
            ids: a.parse().ok()?..b.parse().ok()?,
        }),
        _ => None,
    }
}

/// The claims alive now.
#[derive(Clone, Debug, Default)]
pub struct Claims {
    live: Vec<Claim>,
}

impl Claims {
    /// A claim appeared. Another host's claim that overlaps is returned (and the new
    /// one is not taken).
    pub fn add(&mut self, c: Claim) -> Result<(), Claim> {
        if let Some(other) = self
            .live
            .iter()
            .find(|o| o.host != c.host && overlap(o, &c))
        {
            return Err(other.clone());
        }
        self.live.retain(|o| o.host != c.host);
        self.live.push(c);
        Ok(())
    }

    /// A claim's token ended: the ids that host had.
    pub fn remove(&mut self, c: &Claim) -> Option<Range<usize>> {
        let at = self.live.iter().position(|o| o == c)?;
        Some(self.live.remove(at).ids)
    }

    /// Whether `host` claims agent `id`.
    pub fn owns(&self, host: u32, id: usize) -> bool {
        self.live
            .iter()
            .any(|c| c.host == host && c.ids.contains(&id))
    }

    pub fn is_empty(&self) -> bool {
        self.live.is_empty()
    }
}

/// Whether two claims share an agent.
pub fn overlap(a: &Claim, b: &Claim) -> bool {
    a.ids.start < b.ids.end && b.ids.start < a.ids.end
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_token_key_round_trips() {
        let c = Claim {
            host: 2,
            ids: 5..10,
        };
        let key = token_key("r-1", &c);
        assert_eq!(key, "swarmrt/r-1/bridge/2/5/10");
        assert_eq!(parse("r-1", &key), Some(c));
        assert_eq!(parse("r-2", &key), None);
        assert_eq!(parse("r-1", "swarmrt/r-1/bridge/2/x/10"), None);
    }

    #[test]
    fn overlapping_claims_of_two_hosts_are_refused_and_a_lost_host_gives_back_its_ids() {
        let mut claims = Claims::default();
        let a = Claim {
            host: 1,
            ids: 5..10,
        };
        assert_eq!(claims.add(a.clone()), Ok(()));
        let b = Claim {
            host: 2,
            ids: 9..12,
        };
        assert_eq!(claims.add(b), Err(a.clone()));
        assert_eq!(
            claims.add(Claim {
                host: 2,
                ids: 10..12
            }),
            Ok(())
        );
        // The same host again (a respawned bridge) replaces its claim.
        assert_eq!(claims.add(a.clone()), Ok(()));
        assert!(claims.owns(1, 9) && !claims.owns(2, 9) && claims.owns(2, 11));
        assert_eq!(claims.remove(&a), Some(5..10));
        assert!(!claims.owns(1, 9));
        assert_eq!(claims.remove(&a), None);
    }
}
