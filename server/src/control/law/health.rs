//! Per-joint derating: over-temperature and overload reduce the joint's speed, then disable it.
//!
//! Each condition has hysteresis so a joint does not chatter around a threshold.
//! Temperature: warning at `temp_warn_c` (reduced speed), critical at `temp_critical_c`
//! (disabled); each level clears `temp_hysteresis_c` below its threshold.
//! Load: a warning needs `|load| ≥ load_warn` for `load_warn_after_us`, a trip needs
//! `|load| ≥ load_critical` for `load_trip_after_us`; a trip holds for at least
//! `overload_cooldown_us` and until the load is below `load_warn - load_hysteresis`.
//! A driver fault disables the joint while the driver reports it.

#[cfg(test)]
mod tests;

/// Thresholds for derating (shared by all joints).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DerateConfig {
    /// Temperature from which the joint runs at reduced speed (°C).
    pub temp_warn_c: f64,
    /// Temperature from which the joint is disabled (°C).
    pub temp_critical_c: f64,
    /// How far below a threshold the temperature must fall to clear it (°C).
    pub temp_hysteresis_c: f64,
    /// Velocity scale of a joint at reduced speed, in (0, 1].
    pub reduced_velocity_scale: f64,
    /// Load (fraction of the servo's rated torque) from which the joint runs at reduced speed.
    pub load_warn: f64,
    /// Load from which the joint trips (is disabled).
    pub load_critical: f64,
    /// How far below `load_warn` the load must fall to clear a warning or a trip.
    pub load_hysteresis: f64,
    /// How long the load must stay at or above `load_warn` to derate (µs).
    pub load_warn_after_us: u64,
    /// How long the load must stay at or above `load_critical` to trip (µs).
    pub load_trip_after_us: u64,
    /// Minimum time a tripped joint stays disabled (µs).
    pub overload_cooldown_us: u64,
}

impl Default for DerateConfig {
    fn default() -> Self {
        Self {
            temp_warn_c: 60.0,
            temp_critical_c: 70.0,
            temp_hysteresis_c: 5.0,
            reduced_velocity_scale: 0.5,
            load_warn: 0.7,
            load_critical: 0.95,
            load_hysteresis: 0.1,
            load_warn_after_us: 200_000,
            load_trip_after_us: 1_000_000,
            overload_cooldown_us: 5_000_000,
        }
    }
}

/// Why a joint is derated or disabled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum HealthCause {
    /// Temperature above a threshold.
    Temperature,
    /// Load above a threshold for too long.
    Overload,
    /// The servo driver reports a fault (error flags, lost replies).
    DriverFault,
}

/// The derate state of one joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum JointHealth {
    /// Full speed.
    Normal,
    /// Reduced speed.
    Reduced(HealthCause),
    /// Disabled: held or limp according to the torque policy.
    Disabled(HealthCause),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
enum Level {
    #[default]
    Normal,
    Warn,
    Critical,
}

/// The health inputs of one joint for one step (already checked for finiteness).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HealthSample {
    /// Temperature (°C), if the servo reports one.
    pub temperature_c: Option<f64>,
    /// Load as a signed fraction of rated torque, if the servo reports one.
    pub load: Option<f64>,
    /// The driver reports a fault.
    pub driver_fault: bool,
}

/// Active conditions of one joint, for the fault list.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct HealthConditions {
    /// Temperature at the warning level.
    pub temperature_warning: bool,
    /// Temperature at the critical level.
    pub over_temperature: bool,
    /// Load at the warning level.
    pub load_warning: bool,
    /// Load tripped.
    pub overload: bool,
    /// Driver fault.
    pub driver_fault: bool,
}

/// Hysteresis and timers of one joint's derating.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HealthTracker {
    temperature: Level,
    load: Level,
    load_warn_since_us: Option<u64>,
    load_critical_since_us: Option<u64>,
    tripped_at_us: Option<u64>,
    driver_fault: bool,
}

impl HealthTracker {
    /// Updates the tracker with one sample at `now_us`.
    pub fn update(&mut self, sample: &HealthSample, config: &DerateConfig, now_us: u64) {
        self.driver_fault = sample.driver_fault;
        if let Some(temp_c) = sample.temperature_c {
            self.update_temperature(temp_c, config);
        }
        self.update_load(sample.load.map(f64::abs), config, now_us);
    }

    fn update_temperature(&mut self, temp_c: f64, config: &DerateConfig) {
        let hysteresis = config.temp_hysteresis_c;
        if self.temperature == Level::Critical && temp_c < config.temp_critical_c - hysteresis {
            self.temperature = Level::Warn;
        }
        if self.temperature == Level::Warn && temp_c < config.temp_warn_c - hysteresis {
            self.temperature = Level::Normal;
        }
        if temp_c >= config.temp_critical_c {
            self.temperature = Level::Critical;
        } else if temp_c >= config.temp_warn_c && self.temperature == Level::Normal {
            self.temperature = Level::Warn;
        }
    }

    fn update_load(&mut self, load: Option<f64>, config: &DerateConfig, now_us: u64) {
        let clear_below = config.load_warn - config.load_hysteresis;
        let above_warn = load.is_some_and(|l| l >= config.load_warn);
        let above_critical = load.is_some_and(|l| l >= config.load_critical);
        let below_clear = load.is_none_or(|l| l < clear_below);
        self.load_warn_since_us = if above_warn {
            Some(self.load_warn_since_us.unwrap_or(now_us))
        } else {
            None
        };
        self.load_critical_since_us = if above_critical {
            Some(self.load_critical_since_us.unwrap_or(now_us))
        } else {
            None
        };
        let held_for = |since: Option<u64>| since.map_or(0, |t| now_us.saturating_sub(t));
        match self.load {
            Level::Critical => {
                let tripped_at_us = self.tripped_at_us.unwrap_or(now_us);
                if now_us.saturating_sub(tripped_at_us) >= config.overload_cooldown_us
                    && below_clear
                {
                    self.load = Level::Normal;
                    self.tripped_at_us = None;
                }
            }
            Level::Warn | Level::Normal => {
                if above_critical
                    && held_for(self.load_critical_since_us) >= config.load_trip_after_us
                {
                    self.load = Level::Critical;
                    self.tripped_at_us = Some(now_us);
                } else if above_warn
                    && held_for(self.load_warn_since_us) >= config.load_warn_after_us
                {
                    self.load = Level::Warn;
                } else if below_clear {
                    self.load = Level::Normal;
                }
            }
        }
    }

    /// The joint's derate state.
    pub fn health(&self) -> JointHealth {
        if self.driver_fault {
            JointHealth::Disabled(HealthCause::DriverFault)
        } else if self.temperature == Level::Critical {
            JointHealth::Disabled(HealthCause::Temperature)
        } else if self.load == Level::Critical {
            JointHealth::Disabled(HealthCause::Overload)
        } else if self.temperature == Level::Warn {
            JointHealth::Reduced(HealthCause::Temperature)
        } else if self.load == Level::Warn {
            JointHealth::Reduced(HealthCause::Overload)
        } else {
            JointHealth::Normal
        }
    }

    /// The active conditions, for the fault list.
    pub fn conditions(&self) -> HealthConditions {
        HealthConditions {
            temperature_warning: self.temperature == Level::Warn,
            over_temperature: self.temperature == Level::Critical,
            load_warning: self.load == Level::Warn,
            overload: self.load == Level::Critical,
            driver_fault: self.driver_fault,
        }
    }
}
