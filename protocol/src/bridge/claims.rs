//! Which host has which agents: each bridge claims its host's ids with a Zenoh
//! liveliness token, `swarmrt/<run>/bridge/<host>/<first>/<end>/<tag>`, that lives as
//! long as the bridge. The token's end is what tells the clock host a host was cut off.
//! The tag is the run's host key's over the claim ([`super::seal`]): a token without
//! the right one is no claim.

use std::ops::Range;

use super::seal::HostKey;

/// One bridge's claim.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Claim {
    pub host: u32,
    pub ids: Range<usize>,
}

/// The token key of a claim, tagged with the run's host key.
pub fn token_key(run: &str, claim: &Claim, key: &HostKey) -> String {
    format!(
        "swarmrt/{run}/bridge/{}/{}/{}/{}",
        claim.host,
        claim.ids.start,
        claim.ids.end,
        key.claim_tag(run, claim.host, &claim.ids)
    )
}

/// Every bridge token of the run.
pub fn tokens(run: &str) -> String {
    format!("swarmrt/{run}/bridge/**")
}

/// The claim a token key makes, if it is one: `Ok` when its tag is the run's host
/// key's, `Err` (a claim to refuse and report) when it is not.
pub fn parse(run: &str, token: &str, key: &HostKey) -> Option<Result<Claim, Claim>> {
    let rest = token.strip_prefix(&format!("swarmrt/{run}/bridge/"))?;
    let f: Vec<&str> = rest.split('/').collect();
    let (h, a, b, tag) = match f[..] {
        [h, a, b, tag] => (h, a, b, tag),
        [h, a, b] => (h, a, b, ""),
        _ => return None,
    };
    let claim = Claim {
        host: h.parse().ok()?,
        ids: a.parse().ok()?..b.parse().ok()?,
    };
    Some(if key.claim_holds(run, claim.host, &claim.ids, tag) {
        Ok(claim)
    } else {
        Err(claim)
    })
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

    /// How many claims are alive.
    pub fn len(&self) -> usize {
        self.live.len()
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
    fn a_token_key_round_trips_and_an_untagged_claim_is_refused() {
        let c = Claim {
            host: 2,
            ids: 5..10,
        };
        let k = HostKey::new([3; 32]);
        let token = token_key("r-1", &c, &k);
        assert!(token.starts_with("swarmrt/r-1/bridge/2/5/10/"), "{token}");
        assert_eq!(parse("r-1", &token, &k), Some(Ok(c.clone())));
        assert_eq!(parse("r-2", &token, &k), None);
        assert_eq!(parse("r-1", "swarmrt/r-1/bridge/2/x/10", &k), None);
        // Without a tag, with another key's, or with another claim's: refused.
        assert_eq!(
            parse("r-1", "swarmrt/r-1/bridge/2/5/10", &k),
            Some(Err(c.clone()))
        );
        let other = token_key("r-1", &c, &HostKey::new([4; 32]));
        assert_eq!(parse("r-1", &other, &k), Some(Err(c.clone())));
        let tag = token.rsplit('/').next().unwrap();
        let wider = format!("swarmrt/r-1/bridge/2/0/10/{tag}");
        assert!(matches!(parse("r-1", &wider, &k), Some(Err(_))));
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
