//! `--rig quanser://CARD_TYPE/ID`: a Quanser HIL card (Q2-USB, Q8-USB, …) driven through
//! the HIL C library of the Quanser SDK for Linux, loaded at run time ([`hil`]); the channel
//! map and scaling come from the scenario's `[rig.quanser]` (docs/quanser.md).
//!
//! The calls, in order. [`Rig::open`]: `hil_open`; `hil_set_encoder_counts` to 0 (the
//! helicopter at rest is `angle_at_zero`); `hil_watchdog_set_analog_expiration_state` with
//! 0 V on both analog channels and `hil_watchdog_start`, before any write; rig-paced,
//! `hil_task_create_encoder_reader` and `hil_task_start` on hardware clock 0 at 1/Ts.
//! [`Rig::read`]: `hil_task_read_encoder` (blocks until the card's next sample) or,
//! host-paced, `hil_read_encoder`; then `hil_watchdog_reload`. [`Rig::write`]:
//! `hil_write_analog` of `V / volts_per_output`. Every stop — [`Rig::stop`], a failed read
//! or write, or the rig dropped — writes 0 V, stops and deletes the task, stops the watchdog
//! and closes the card, once.
//!
//! The card's watchdog is the safety below the controller: not reloaded within
//! `watchdog_s`, the card sets 0 V and refuses writes. The rig then reports
//! [`Reading::watchdog`] (the reload said it came too late, or a write was refused and
//! `hil_watchdog_is_expired` says why), and the flight stops with `watchdog`.
//!
//! Counts become angles in the runtime's encoder model, mounted by [`Rig::encoder_mount`]:
//! `angle = sign · 2π · counts / counts_per_rev + angle_at_zero`.

pub mod hil;

use std::sync::Arc;

use helictl_control::sensor::EncoderMount;
use helictl_core::Real;
use helictl_scenario::{QuanserConfig, QuanserPacing};

use crate::clock::now_ns;
use crate::rig::{Actuation, Pacing, Reading, Rig, RigError, RigInfo};
use hil::{Card, HilError, HilLibrary, LoadError};

/// The card of `quanser://CARD_TYPE/ID`: `(CARD_TYPE, ID)`, or what is wrong with it.
pub fn parse_uri(uri: &str) -> Result<(String, String), String> {
    let rest = uri
        .strip_prefix("quanser://")
        .ok_or_else(|| format!("`{uri}` is not a quanser://CARD_TYPE/ID address"))?;
    let (card, id) = rest.split_once('/').ok_or_else(|| {
        format!("`{uri}`: the card identifier is missing (quanser://CARD_TYPE/ID, e.g. quanser://q2_usb/0)")
    })?;
    if card.is_empty() || !card.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
        return Err(format!(
            "`{uri}`: the card type `{card}` is not a Quanser card type (letters, digits and `_`, e.g. q2_usb, q8_usb)"
        ));
    }
    if id.is_empty() || id.contains('\0') {
        return Err(format!(
            "`{uri}`: the card identifier is empty (e.g. 0 for the first card of its type)"
        ));
    }
    Ok((card.to_string(), id.to_string()))
}

/// A Quanser HIL card as a rig (see the module docs).
pub struct QuanserRig {
    lib: Arc<HilLibrary>,
    card_type: String,
    id: String,
    cfg: QuanserConfig,
    angle_at_zero: [Real; 2],
    sample_period: Real,
    card: Option<Card>,
    watchdog_started: bool,
    expired: bool,
    sample: u64,
}

impl QuanserRig {
    /// The card `card_type`/`id` wired as `cfg` says (its `angle_at_zero` resolved, see
    /// [`helictl_scenario::Scenario::quanser`]), sampled every `sample_period` seconds.
    /// Loads the HIL library now (not the card: [`Rig::open`] does), so a missing library
    /// is an error before anything starts.
    pub fn new(
        card_type: &str,
        id: &str,
        cfg: &QuanserConfig,
        sample_period: Real,
    ) -> Result<QuanserRig, LoadError> {
        Ok(QuanserRig::with_library(
            HilLibrary::load()?,
            card_type,
            id,
            cfg,
            sample_period,
        ))
    }

    /// [`new`](Self::new) with a library already loaded (e.g. [`HilLibrary::load_from`]).
    pub fn with_library(
        lib: HilLibrary,
        card_type: &str,
        id: &str,
        cfg: &QuanserConfig,
        sample_period: Real,
    ) -> QuanserRig {
        QuanserRig {
            lib: Arc::new(lib),
            card_type: card_type.into(),
            id: id.into(),
            cfg: *cfg,
            angle_at_zero: cfg.angle_at_zero.unwrap_or([0.0; 2]),
            sample_period,
            card: None,
            watchdog_started: false,
            expired: false,
            sample: 0,
        }
    }

    /// The path of the HIL library in use.
    pub fn library_path(&self) -> &str {
        self.lib.path()
    }

    fn pacing(&self) -> Pacing {
        match self.cfg.pacing {
            QuanserPacing::Rig => Pacing::Rig,
            QuanserPacing::Host => Pacing::Host,
        }
    }

    /// The card's outputs for helicopter voltages `v`.
    fn card_volts(&self, v: [Real; 2]) -> [f64; 2] {
        [
            v[0] / self.cfg.volts_per_output[0],
            v[1] / self.cfg.volts_per_output[1],
        ]
    }

    /// Opens and configures the card (the module docs' order); `self.card` holds it from
    /// the first call on, so a failure part-way is shut down like any other.
    fn open_card(&mut self) -> Result<(), HilError> {
        let card = self.lib.open(&self.card_type, &self.id)?;
        let card = self.card.insert(card);
        card.set_encoder_counts(&self.cfg.encoder_channels, [0, 0])?;
        card.watchdog_set_analog_expiration_state(&self.cfg.analog_channels, [0.0; 2])?;
        card.watchdog_start(self.cfg.watchdog_s)?;
        self.watchdog_started = true;
        if self.cfg.pacing == QuanserPacing::Rig {
            // room for the samples of one watchdog timeout: a loop stalled longer than that
            // stops on the watchdog, never on a full buffer
            let samples = (self.cfg.watchdog_s / self.sample_period)
                .ceil()
                .clamp(2.0, 1e6) as u32;
            card.start_encoder_task(
                &self.cfg.encoder_channels,
                samples,
                1.0 / self.sample_period,
            )?;
        }
        Ok(())
    }

    /// The safe shutdown, once: 0 V, the task stopped and deleted, the watchdog stopped,
    /// the card closed. Every step runs whatever the one before returned; the first error
    /// is returned (a 0 V write the expired watchdog refused is no error: the card holds
    /// 0 V itself).
    fn shutdown(&mut self) -> Result<(), HilError> {
        let Some(mut card) = self.card.take() else {
            return Ok(());
        };
        let zero = match card.write_analog(&self.cfg.analog_channels, [0.0; 2]) {
            Err(_) if self.expired || card.watchdog_is_expired() == Ok(true) => Ok(()),
            r => r,
        };
        let task = card.delete_task();
        let watchdog = if std::mem::take(&mut self.watchdog_started) {
            card.watchdog_stop()
        } else {
            Ok(())
        };
        let closed = card.close();
        zero.and(task).and(watchdog).and(closed)
    }

    /// A failed call: the card shut down at once (never left driven), the error returned.
    fn fail(&mut self, e: HilError) -> RigError {
        let _ = self.shutdown();
        RigError::Failed(format!("{}: {e}", self.name()))
    }

    fn name(&self) -> String {
        format!("quanser://{}/{}", self.card_type, self.id)
    }

    fn not_open(&self) -> RigError {
        RigError::Failed(format!("{}: the card is not open", self.name()))
    }
}

impl Rig for QuanserRig {
    fn open(&mut self) -> Result<RigInfo, RigError> {
        self.shutdown()
            .map_err(|e| RigError::Failed(e.to_string()))?;
        self.expired = false;
        self.sample = 0;
        if let Err(e) = self.open_card() {
            let _ = self.shutdown();
            return Err(RigError::Refused(format!(
                "{} (HIL library {}): {e}",
                self.name(),
                self.lib.path()
            )));
        }
        Ok(RigInfo::of_voltages(
            self.name(),
            self.pacing(),
            self.sample_period,
            self.cfg.counts_per_rev,
        ))
    }

    fn arm(&mut self) -> Result<(), RigError> {
        Ok(())
    }

    fn read(&mut self, deadline: u64) -> Result<Reading, RigError> {
        let Some(card) = self.card.as_ref() else {
            return Err(self.not_open());
        };
        let counts = match self.cfg.pacing {
            QuanserPacing::Rig => card.task_read_encoder(),
            QuanserPacing::Host => card.read_encoder(&self.cfg.encoder_channels),
        };
        let received_ns = now_ns();
        let reloaded = if self.expired {
            Ok(false)
        } else {
            card.watchdog_reload()
        };
        let (counts, reloaded) = match counts.and_then(|c| reloaded.map(|r| (c, r))) {
            Ok(x) => x,
            Err(e) => return Err(self.fail(e)),
        };
        self.expired |= !reloaded;
        let sample = match self.cfg.pacing {
            QuanserPacing::Rig => self.sample,
            QuanserPacing::Host => deadline,
        };
        self.sample += 1;
        Ok(Reading {
            sample,
            counts: [i64::from(counts[0]), i64::from(counts[1])],
            received_ns,
            applied: None,
            watchdog: self.expired,
        })
    }

    fn write(&mut self, _answers: u64, out: &Actuation) -> Result<(), RigError> {
        let volts = out.volts;
        if self.expired {
            // the card holds 0 V and refuses writes until cleared: the next reading says so
            return Ok(());
        }
        let out = self.card_volts(volts);
        let Some(card) = self.card.as_ref() else {
            return Err(self.not_open());
        };
        if !(out[0].is_finite() && out[1].is_finite()) {
            let msg = format!("{}: refusing to write {out:?} V", self.name());
            let _ = self.shutdown();
            return Err(RigError::Failed(msg));
        }
        match card.write_analog(&self.cfg.analog_channels, out) {
            Ok(()) => Ok(()),
            Err(e) => {
                if card.watchdog_is_expired() == Ok(true) {
                    self.expired = true;
                    Ok(())
                } else {
                    Err(self.fail(e))
                }
            }
        }
    }

    fn stop(&mut self) -> Result<(), RigError> {
        self.shutdown()
            .map_err(|e| RigError::Failed(format!("{}: {e}", self.name())))
    }

    fn encoder_mount(&self) -> Option<EncoderMount> {
        Some(EncoderMount {
            counts_per_rev: self.cfg.counts_per_rev,
            sign: self.cfg.encoder_sign.map(|s| if s < 0 { -1 } else { 1 }),
            angle_at_zero: self.angle_at_zero,
        })
    }
}

impl Drop for QuanserRig {
    fn drop(&mut self) {
        // the last resort: however the rig goes away, its motors are not left driven
        let _ = self.shutdown();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_card_address_is_type_slash_identifier() {
        assert_eq!(
            parse_uri("quanser://q2_usb/0").unwrap(),
            ("q2_usb".into(), "0".into())
        );
        assert_eq!(
            parse_uri("quanser://q8_usb/0@tcpip://host:17001")
                .unwrap()
                .1,
            "0@tcpip://host:17001"
        );
        for (bad, says) in [
            ("quanser://q2_usb", "identifier is missing"),
            ("quanser://q2_usb/", "identifier is empty"),
            ("quanser:///0", "card type"),
            ("quanser://q2-usb/0", "card type"),
            ("udp://q2_usb/0", "not a quanser"),
        ] {
            let e = parse_uri(bad).unwrap_err();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }

    #[test]
    fn a_missing_library_names_the_path_and_the_variable() {
        let e = HilLibrary::load_from(std::path::Path::new("/nonexistent/libhil.so"))
            .err()
            .unwrap();
        let m = e.to_string();
        assert!(m.contains("/nonexistent/libhil.so"), "{m}");
        assert!(m.contains(hil::LIBRARY_ENV), "{m}");
        // a library that is not the HIL library: the first function it lacks is named
        let e = HilLibrary::load_from(std::path::Path::new("libm.so.6"))
            .err()
            .unwrap();
        let m = e.to_string();
        assert!(m.contains("libm.so.6") && m.contains("`hil_open`"), "{m}");
        assert!(m.contains(hil::LIBRARY_ENV), "{m}");
    }
}
