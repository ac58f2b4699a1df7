//! `--rig sim`: the scenario's true plant in this process, integrated over the real elapsed
//! time between calls, so that a late step hurts as it would on hardware. Host-paced.

use helictl_core::Real;
use helictl_scenario::Scenario;

use crate::clock::now_ns;
use crate::plant::VirtualPlant;
use crate::rig::{Actuation, Pacing, Reading, Rig, RigError, RigInfo};

/// The in-process simulated rig (see the module docs).
pub struct SimRig {
    plant: VirtualPlant,
    sample_period: Real,
    counts_per_rev: [u32; 2],
    start_ns: u64,
}

impl SimRig {
    /// The true plant, initial state and encoder of a validated single-case `scenario`.
    pub fn new(scenario: &Scenario) -> Self {
        SimRig {
            plant: VirtualPlant::new(scenario),
            sample_period: scenario.sim.sample_period,
            counts_per_rev: scenario.sensor.counts_per_rev,
            start_ns: 0,
        }
    }

    /// The simulated plant (its true state, for tests and logs).
    pub fn plant(&self) -> &VirtualPlant {
        &self.plant
    }

    fn catch_up(&mut self) -> Result<u64, RigError> {
        let now = now_ns();
        let t = (now - self.start_ns) as Real * 1e-9;
        self.plant
            .advance_to(t)
            .map_err(|e| RigError::Failed(format!("the simulated plant failed: {e}")))?;
        Ok(now)
    }
}

impl Rig for SimRig {
    fn open(&mut self) -> Result<RigInfo, RigError> {
        self.plant.reset();
        self.start_ns = now_ns();
        Ok(RigInfo::of_voltages(
            "sim".into(),
            Pacing::Host,
            self.sample_period,
            self.counts_per_rev,
        ))
    }

    fn arm(&mut self) -> Result<(), RigError> {
        Ok(())
    }

    fn read(&mut self, deadline: u64) -> Result<Reading, RigError> {
        let applied = self.plant.v;
        let now = self.catch_up()?;
        let c = self.plant.counts();
        Ok(Reading {
            sample: deadline,
            counts: [i64::from(c[0]), i64::from(c[1])],
            received_ns: now,
            applied: Some(applied),
            watchdog: false,
        })
    }

    fn write(&mut self, _answers: u64, out: &Actuation) -> Result<(), RigError> {
        let volts = out.volts;
        self.catch_up()?;
        self.plant.v = volts;
        Ok(())
    }

    fn stop(&mut self) -> Result<(), RigError> {
        // Record the state up to now under the old voltage, then 0 V.
        let r = self.catch_up();
        self.plant.v = [0.0; 2];
        r.map(|_| ())
    }
}

/// `--rig sim:lockstep`: the scenario's true plant in this process, advanced exactly one
/// sample period per sample whatever the wall clock, by the offline loop's integrator
/// (`sim.integrator`, `sim.substeps`) from `t = 0` at arming, without end stops, its encoder
/// restarted at arming. A flight against it takes the samples `helictl run --supervisor`
/// takes (the same plant, integrator and encoder; the supervisor as the command stage), so
/// it checks the flight's logic against the offline run without the wall clock's noise.
/// Rig-paced on the monotonic clock: sample k is ready at `open + k·Ts` (a late loop gets
/// it late, but the plant has still moved exactly one period), so the flight's recorder and
/// status line keep their real-time pace.
pub struct LockstepRig {
    plant: helictl_control::uncertainty::TruePlant,
    integrator: helictl_control::integrate::Integrator,
    encoder: helictl_control::sensor::Encoder,
    sample_period: Real,
    counts_per_rev: [u32; 2],
    x0: [Real; 4],
    x: [Real; 4],
    /// Readings so far (the rig's sample index).
    sample: u64,
    /// Periods integrated since arming.
    k: u64,
    armed: bool,
    v: [Real; 2],
    start_ns: u64,
}

impl LockstepRig {
    /// The true plant, initial state, integrator and encoder of a validated single-case
    /// `scenario`.
    pub fn new(scenario: &Scenario) -> Self {
        let x0 = scenario.initial.to_array();
        LockstepRig {
            plant: scenario.true_plant(),
            integrator: scenario.integrator(),
            encoder: helictl_control::sensor::Encoder::new(&scenario.sensor),
            sample_period: scenario.sim.sample_period,
            counts_per_rev: scenario.sensor.counts_per_rev,
            x0,
            x: x0,
            sample: 0,
            k: 0,
            armed: false,
            v: [0.0; 2],
            start_ns: 0,
        }
    }

    /// The true state `[θ, ψ, θ̇, ψ̇]` now.
    pub fn state(&self) -> [Real; 4] {
        self.x
    }
}

impl Rig for LockstepRig {
    fn open(&mut self) -> Result<RigInfo, RigError> {
        self.x = self.x0;
        (self.sample, self.k, self.armed, self.v) = (0, 0, false, [0.0; 2]);
        self.encoder.reset();
        self.start_ns = now_ns();
        Ok(RigInfo::of_voltages(
            "sim:lockstep".into(),
            Pacing::Rig,
            self.sample_period,
            self.counts_per_rev,
        ))
    }

    fn arm(&mut self) -> Result<(), RigError> {
        // The plant starts at arming, as the offline run starts at t = 0.
        self.armed = true;
        self.encoder.reset();
        Ok(())
    }

    fn read(&mut self, _deadline: u64) -> Result<Reading, RigError> {
        let period_ns = (self.sample_period * 1e9).round() as u64;
        crate::clock::sleep_until(self.start_ns + (self.sample + 1) * period_ns);
        let c = self.encoder.counts([self.x[0], self.x[1]]);
        let r = Reading {
            sample: self.sample,
            counts: c,
            received_ns: now_ns(),
            applied: Some(self.v),
            watchdog: false,
        };
        self.sample += 1;
        Ok(r)
    }

    fn write(&mut self, _answers: u64, out: &Actuation) -> Result<(), RigError> {
        let volts = out.volts;
        self.v = volts;
        if !self.armed {
            return Ok(()); // at rest until armed
        }
        let ts = self.sample_period;
        let (t0, t1) = (self.k as Real * ts, (self.k + 1) as Real * ts);
        let mut rhs = self
            .plant
            .with_input(&helictl_core::Vec2::new(volts[0], volts[1]));
        self.integrator
            .advance(&mut rhs, t0, t1, &mut self.x)
            .map_err(|e| {
                RigError::Failed(format!("the simulated plant failed at t = {t1} s: {e}"))
            })?;
        self.k += 1;
        Ok(())
    }

    fn stop(&mut self) -> Result<(), RigError> {
        self.v = [0.0; 2];
        Ok(())
    }
}
