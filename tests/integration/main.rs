//! The one integration-test target (as ripgrep does): it drives the `softmanip` binary and the
//! libraries together. Each area has its own module.

mod bags;
mod dds;
mod experiment;
mod msgs;
mod rclpy;
mod reliability;
mod render;
mod rllte;
mod ros;
mod sim;
mod slurm;
mod swap;
mod tensorboard;
mod util;
