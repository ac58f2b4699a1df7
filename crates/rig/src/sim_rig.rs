//! `--rig sim`: the scenario's true plant in this process, integrated over the real elapsed
//! time between calls, so that a late step hurts as it would on hardware. Host-paced.

use helictl_core::Real;
use helictl_scenario::Scenario;

use crate::clock::now_ns;
use crate::plant::VirtualPlant;
use crate::protocol::Command;
use crate::rig::{Pacing, Reading, Rig, RigError, RigInfo};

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
        Ok(RigInfo {
            name: "sim".into(),
            pacing: Pacing::Host,
            sample_period: self.sample_period,
            counts_per_rev: self.counts_per_rev,
        })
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

    fn write(
        &mut self,
        _answers: u64,
        _command: &Command,
        volts: [Real; 2],
    ) -> Result<(), RigError> {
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
