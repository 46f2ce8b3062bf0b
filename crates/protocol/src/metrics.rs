//! Run statistics for outside tools (the thesis simulator's "Statistics" pane, Ch. 5.1.1 d),
//! published as JSON on `telemetry/metrics` and written as CSV rows.

use serde::{Deserialize, Serialize};

/// Column names of [`MetricsSample::csv_row`], in order, without a newline.
pub const METRICS_CSV_HEADER: &str = "t,tick,robots,coverage_m2,mean_speed,mean_density,mean_separation,separation_std,mean_neighbors,components,collisions,delivered,dropped,late_frames";

/// One sample of the swarm's statistics. Means over an empty set are 0 (JSON has no NaN).
/// Counters (`collisions`, `delivered`, `dropped`, `late_frames`) are totals since the
/// start of the run.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct MetricsSample {
    /// Simulated time [s].
    pub t: f64,
    /// World tick.
    pub tick: u64,
    /// Live robots.
    pub robots: u32,
    /// Area of the union of the robots' R_s discs within free space [m²].
    pub coverage_m2: f64,
    /// Mean robot speed [m/s].
    pub mean_speed: f64,
    /// Mean of the broadcast densities ρ_i.
    pub mean_density: f64,
    /// Mean distance between robots within R_c of each other [m].
    pub mean_separation: f64,
    /// Standard deviation of those distances [m].
    pub separation_std: f64,
    /// Mean number of robots within R_c of a robot.
    pub mean_neighbors: f64,
    /// Connected components of the radio graph.
    pub components: u32,
    /// Moves blocked by an obstacle or the bounds.
    pub collisions: u64,
    /// Broadcasts delivered to a receiver.
    pub delivered: u64,
    /// Broadcasts to a receiver in range that the radio lost.
    pub dropped: u64,
    /// Robot outputs that arrived too late for their tick.
    pub late_frames: u64,
}

impl MetricsSample {
    /// The sample as one CSV line matching [`METRICS_CSV_HEADER`], without a newline.
    /// Floats are written in Rust's shortest round-trip form.
    pub fn csv_row(&self) -> String {
        format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            self.t,
            self.tick,
            self.robots,
            self.coverage_m2,
            self.mean_speed,
            self.mean_density,
            self.mean_separation,
            self.separation_std,
            self.mean_neighbors,
            self.components,
            self.collisions,
            self.delivered,
            self.dropped,
            self.late_frames
        )
    }

    /// The sample as JSON, as published on `telemetry/metrics`.
    pub fn to_json(&self) -> String {
        // A struct of numbers always serialises; non-finite floats become `null`.
        serde_json::to_string(self).unwrap_or_default()
    }

    /// Parse a JSON sample.
    pub fn from_json(s: &str) -> Result<MetricsSample, serde_json::Error> {
        serde_json::from_str(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_row_matches_header() {
        let m = MetricsSample {
            t: 1.5,
            tick: 30,
            robots: 4,
            coverage_m2: 2.25,
            components: 1,
            late_frames: 3,
            ..Default::default()
        };
        let row = m.csv_row();
        assert_eq!(
            row.split(',').count(),
            METRICS_CSV_HEADER.split(',').count()
        );
        assert_eq!(row, "1.5,30,4,2.25,0,0,0,0,0,1,0,0,0,3");
        let back = MetricsSample::from_json(&m.to_json()).expect("json");
        assert_eq!(back, m);
    }
}
