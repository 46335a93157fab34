//! End-to-end tests of asha-operator against a fake robot on 127.0.0.1 (no robot server needed).

mod binary;
mod fake_robot;
mod link;
mod station;
