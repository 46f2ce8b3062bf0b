//! The simulated radio (Ch. 4.3.1 c.1: a robot learns its neighbours' variables over a
//! wireless link of range R_c, and measures their relative positions).
//!
//! Every random draw is a pure function of `(seed, tick, sender, receiver, purpose)`: a
//! fresh stream is seeded from a SplitMix64 hash of the tuple. So a draw never depends on
//! how many other draws were made before it or in which order robots are visited —
//! adding a robot, removing one or iterating differently cannot change what any other
//! pair experiences, and a run is reproducible from its seed alone.
//!
//! The stream itself is SplitMix64 ([`PairRng`]), not ChaCha: a swarm of 1000 robots
//! makes ~60 000 (sender, receiver) draws per tick, and seeding a ChaCha8 block per draw
//! cost more than the rest of the tick. SplitMix64 passes BigCrush, and the only thing
//! asked of it here is a handful of uniform and Gaussian variates per tuple.

use fluidswarm_scenario::{LossModel, RadioSpec};
use rand::{Rng, RngCore};
use rand_distr::{Distribution, Normal};

/// What a draw is for; part of the hash so the loss and noise streams are independent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub enum Purpose {
    /// Whether a broadcast is delivered.
    Loss = 0x6c6f_7373,
    /// Gaussian noise on the measured relative position.
    Noise = 0x6e6f_6973,
    /// Gaussian noise on a laser scan's range (the "receiver" is the beam).
    Scan = 0x7363_616e,
}

/// SplitMix64's finaliser: a bijective, well-mixing hash of one u64.
fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The random stream of one tuple: SplitMix64 from a hashed seed.
#[derive(Debug, Clone)]
pub struct PairRng {
    state: u64,
}

impl RngCore for PairRng {
    fn next_u32(&mut self) -> u32 {
        (self.next_u64() >> 32) as u32
    }

    fn next_u64(&mut self) -> u64 {
        let out = splitmix(self.state);
        self.state = self.state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        out
    }

    fn fill_bytes(&mut self, dst: &mut [u8]) {
        for chunk in dst.chunks_mut(8) {
            let bytes = self.next_u64().to_le_bytes();
            chunk.copy_from_slice(&bytes[..chunk.len()]);
        }
    }
}

/// The radio channel's parameters and seed.
#[derive(Debug, Clone, PartialEq)]
pub struct Radio {
    seed: u64,
    loss: f64,
    model: LossModel,
    noise_std: f64,
}

impl Radio {
    /// A channel with loss probability `loss` ∈ [0, 1] (clamped), the given loss model and
    /// position-noise standard deviation `noise_std` ≥ 0 [m] (non-finite or negative: 0).
    pub fn new(seed: u64, loss: f64, model: LossModel, noise_std: f64) -> Radio {
        Radio {
            seed,
            loss: if loss.is_nan() {
                0.0
            } else {
                loss.clamp(0.0, 1.0)
            },
            model,
            noise_std: if noise_std.is_finite() && noise_std > 0.0 {
                noise_std
            } else {
                0.0
            },
        }
    }

    /// Loss probability in force, in [0, 1].
    pub fn loss(&self) -> f64 {
        self.loss
    }

    /// Position-noise standard deviation in force [m], ≥ 0.
    pub fn noise_std(&self) -> f64 {
        self.noise_std
    }

    /// The same channel (seed and loss model) with new loss and noise (fault injection).
    pub fn with(&self, loss: Option<f64>, noise_std: Option<f64>) -> Radio {
        Radio::new(
            self.seed,
            loss.unwrap_or(self.loss),
            self.model,
            noise_std.unwrap_or(self.noise_std),
        )
    }

    /// The channel of a scenario's `[radio]` table.
    pub fn from_spec(seed: u64, spec: &RadioSpec) -> Radio {
        Radio::new(seed, spec.loss, spec.loss_model, spec.noise_std)
    }

    /// The random stream of one `(tick, sender, receiver, purpose)`.
    pub fn rng(&self, tick: u64, sender: u32, receiver: u32, purpose: Purpose) -> PairRng {
        let mut h = splitmix(self.seed);
        for word in [tick, u64::from(sender), u64::from(receiver), purpose as u64] {
            h = splitmix(h ^ word);
        }
        PairRng { state: h }
    }

    /// Probability that a broadcast over `distance` from a sender of range `comm_radius`
    /// is lost: `loss` (constant model) or `loss·(d/R_c)²` (distance model), in [0, 1].
    pub fn loss_probability(&self, distance: f64, comm_radius: f64) -> f64 {
        match self.model {
            LossModel::Constant => self.loss,
            LossModel::Distance => {
                if comm_radius > 0.0 {
                    (self.loss * (distance / comm_radius).powi(2)).clamp(0.0, 1.0)
                } else {
                    1.0
                }
            }
        }
    }

    /// Whether the broadcast `sender` made at `tick` reaches `receiver`, `distance` away.
    /// Range is the caller's business (beyond R_c nothing is even attempted); this is the
    /// loss draw only. loss = 0 delivers everything, loss = 1 nothing.
    pub fn delivered(
        &self,
        tick: u64,
        sender: u32,
        receiver: u32,
        distance: f64,
        comm_radius: f64,
    ) -> bool {
        self.delivered_over(tick, sender, receiver, || distance, comm_radius)
    }

    /// [`Radio::delivered`] with the distance computed by `distance` only when the loss
    /// model asks for it (the distance model): the same draw, without a square root per
    /// pair under constant loss.
    pub fn delivered_over(
        &self,
        tick: u64,
        sender: u32,
        receiver: u32,
        distance: impl FnOnce() -> f64,
        comm_radius: f64,
    ) -> bool {
        let p = match self.model {
            LossModel::Constant => self.loss,
            LossModel::Distance => self.loss_probability(distance(), comm_radius),
        };
        if p <= 0.0 {
            return true;
        }
        let u: f64 = self.rng(tick, sender, receiver, Purpose::Loss).random();
        u >= p
    }

    /// Noise N(0, σ²) per axis on the relative position `receiver` measures of `sender` in
    /// the frame of `tick` [m]; zero when σ = 0.
    pub fn noise(&self, tick: u64, sender: u32, receiver: u32) -> [f64; 2] {
        if self.noise_std == 0.0 {
            return [0.0, 0.0];
        }
        let Ok(normal) = Normal::new(0.0, self.noise_std) else {
            return [0.0, 0.0];
        };
        let mut rng = self.rng(tick, sender, receiver, Purpose::Noise);
        [normal.sample(&mut rng), normal.sample(&mut rng)]
    }

    /// Noise N(0, σ²) on beam `beam` of robot `id`'s scan in the frame of `tick` [m];
    /// zero when σ = 0. Drawn from the run's seed like the radio's, so a scan replays.
    pub fn range_noise(&self, tick: u64, id: u32, beam: u32, sigma: f64) -> f64 {
        if !(sigma.is_finite() && sigma > 0.0) {
            return 0.0;
        }
        let Ok(normal) = Normal::new(0.0, sigma) else {
            return 0.0;
        };
        normal.sample(&mut self.rng(tick, id, beam, Purpose::Scan))
    }
}
