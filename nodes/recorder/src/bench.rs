//! `softmanip bench recorder`: how many messages per second the bag writer puts on disk.
//!
//! Each simulated step writes the five topics of one environment (robot state, object state,
//! actuator command, intrinsic reward, step outcome) with smoothly moving values, so zstd sees
//! data like a real run's rather than zeros or noise. Timed: serialising to CDR, writing,
//! chunk compression and the final summary and fsync. Not timed: making up the values.

use std::fmt;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use softmanip_msgs::{
    ActuatorCommand, Header, IntrinsicReward, ObjectState, RobotState, StepOutcome, Time,
};

use crate::{BagError, BagWriter, OfferedQos, WriterOptions};

/// What to write.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// The bag directory to create (it must not exist yet); removed afterwards unless `keep`.
    pub bag_dir: PathBuf,
    pub steps: u64,
    pub robot_points: usize,
    pub object_points: usize,
    pub actuators: usize,
    pub writer: WriterOptions,
    pub keep: bool,
}

impl BenchOptions {
    /// 20,000 steps (100,000 messages) of a Pusher-sized robot: 40 points, 10 actuators, and a
    /// 16-point object.
    pub fn new(bag_dir: impl Into<PathBuf>) -> Self {
        Self {
            bag_dir: bag_dir.into(),
            steps: 20_000,
            robot_points: 40,
            object_points: 16,
            actuators: 10,
            writer: WriterOptions::default(),
            keep: false,
        }
    }
}

/// What was measured.
#[derive(Debug, Clone)]
pub struct BenchReport {
    pub messages: u64,
    pub payload_bytes: u64,
    pub file_bytes: u64,
    pub elapsed: Duration,
}

impl BenchReport {
    pub fn messages_per_second(&self) -> f64 {
        self.messages as f64 / self.elapsed.as_secs_f64()
    }

    pub fn payload_mib_per_second(&self) -> f64 {
        self.payload_bytes as f64 / (1024.0 * 1024.0) / self.elapsed.as_secs_f64()
    }
}

impl fmt::Display for BenchReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mib = |bytes: u64| bytes as f64 / (1024.0 * 1024.0);
        write!(
            f,
            "recorder: {} messages, {:.1} MiB of CDR -> {:.1} MiB on disk in {:.3} s: \
             {:.0} messages/s, {:.1} MiB/s of payload",
            self.messages,
            mib(self.payload_bytes),
            mib(self.file_bytes),
            self.elapsed.as_secs_f64(),
            self.messages_per_second(),
            self.payload_mib_per_second()
        )
    }
}

/// Values of a body of `points` points swaying about a drifting centre.
fn body_points(points: usize, step: u64, phase: f64) -> (Vec<f64>, Vec<f64>) {
    let t = step as f64 * 0.01;
    let mut positions = Vec::with_capacity(2 * points);
    let mut velocities = Vec::with_capacity(2 * points);
    for i in 0..points {
        let offset = i as f64 * 0.1 + phase;
        positions.push(0.3 * t + offset + 0.02 * (3.0 * t + offset).sin());
        positions.push(0.5 + 0.1 * (i % 4) as f64 + 0.02 * (5.0 * t + offset).cos());
        velocities.push(0.3 + 0.06 * (3.0 * t + offset).cos());
        velocities.push(-0.1 * (5.0 * t + offset).sin());
    }
    (positions, velocities)
}

fn mean_xy(values: &[f64]) -> [f64; 2] {
    let n = (values.len() / 2).max(1) as f64;
    let (sx, sy) = values
        .chunks_exact(2)
        .fold((0.0, 0.0), |(sx, sy), p| (sx + p[0], sy + p[1]));
    [sx / n, sy / n]
}

/// Writes the benchmark bag and reports the rate.
pub fn bench_recorder(options: &BenchOptions) -> Result<BenchReport, BagError> {
    let qos = OfferedQos::RCLCPP_DEFAULT;
    let mut writer = BagWriter::create(&options.bag_dir, options.writer.clone())?;
    let robot = writer.add_topic_for::<RobotState>("/robot/state", &qos)?;
    let object = writer.add_topic_for::<ObjectState>("/object/state", &qos)?;
    let command = writer.add_topic_for::<ActuatorCommand>("/robot/command", &qos)?;
    let reward = writer.add_topic_for::<IntrinsicReward>("/reward/intrinsic", &qos)?;
    let outcome = writer.add_topic_for::<StepOutcome>("/step/outcome", &qos)?;

    let mut elapsed = Duration::ZERO;
    let dt = 0.01;
    for step in 0..options.steps {
        let stamp = Time::from_secs_f64(step as f64 * dt);
        let header = Header::new(stamp, "world");
        let log_time = 1_700_000_000_000_000_000 + step * 10_000_000;
        let publish_time = stamp.to_nanos() as u64;
        let (positions, velocities) = body_points(options.robot_points, step, 0.0);
        let robot_state = RobotState {
            header: header.clone(),
            step,
            episode: (step / 1000) as u32,
            center_of_mass: mean_xy(&positions),
            center_of_mass_velocity: mean_xy(&velocities),
            features: positions.iter().chain(&velocities).copied().collect(),
            point_positions: positions,
            point_velocities: velocities,
            episode_end: false,
        };
        let (positions, velocities) = body_points(options.object_points, step, 7.0);
        let object_state = ObjectState {
            header: header.clone(),
            step,
            episode: robot_state.episode,
            center_of_mass: mean_xy(&positions),
            center_of_mass_velocity: mean_xy(&velocities),
            orientation: (step as f64 * 0.003).sin(),
            angular_velocity: 0.003 * (step as f64 * 0.003).cos(),
            features: positions.iter().chain(&velocities).copied().collect(),
            point_positions: positions,
            point_velocities: velocities,
            episode_end: false,
        };
        let actuator_command = ActuatorCommand {
            header: header.clone(),
            step,
            targets: (0..options.actuators)
                .map(|i| 0.6 + 0.6 * (step as f64 * 0.07 + i as f64).sin())
                .collect(),
        };
        let ir = 0.1 / (1.0 + step as f64 * 0.001);
        let io = 0.2 / (1.0 + step as f64 * 0.002);
        let intrinsic = IntrinsicReward {
            header: header.clone(),
            step,
            ir,
            io,
            lambda_robot: 0.5,
            lambda_object: 1.0,
            total: 0.5 * ir + io,
        };
        let step_outcome = StepOutcome {
            header,
            step,
            episode: robot_state.episode,
            reward: 0.01 * (step as f64 * 0.02).cos(),
            terminated: false,
            truncated: step % 1000 == 999,
            success: false,
            unstable: false,
        };

        let started = Instant::now();
        writer.write_message(robot, log_time, publish_time, &robot_state)?;
        writer.write_message(object, log_time + 1_000, publish_time, &object_state)?;
        writer.write_message(command, log_time + 2_000, publish_time, &actuator_command)?;
        writer.write_message(reward, log_time + 3_000, publish_time, &intrinsic)?;
        writer.write_message(outcome, log_time + 4_000, publish_time, &step_outcome)?;
        elapsed += started.elapsed();
    }
    let payload_bytes = writer.payload_bytes();
    let started = Instant::now();
    let info = writer.finish()?;
    elapsed += started.elapsed();
    if !options.keep {
        std::fs::remove_dir_all(&options.bag_dir).map_err(BagError::io(&options.bag_dir))?;
    }
    Ok(BenchReport {
        messages: info.message_count,
        payload_bytes,
        file_bytes: info.file_size,
        elapsed,
    })
}
