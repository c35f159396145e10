//! The integration tests, one binary (so CI links one instead of two dozen), a module
//! per area. Tests that need a process of their own stay apart: `tests/no_alloc.rs`
//! (a counting global allocator) and `tests/lean.rs` (built without default features).

#[path = "../common/mod.rs"]
mod common;

mod actors;
mod benchmark;
mod bootstrap;
mod callback;
mod candidates;
mod cli_combine;
mod cli_policies;
mod cli_reproduce;
mod cli_seeds;
mod combine;
mod continuous_evaluate;
mod continuous_fqe;
mod continuous_logs;
mod continuous_models;
mod document;
mod env;
mod evaluate;
mod experiment;
mod fqe;
mod fqe_floor;
mod gradients;
mod importance;
mod mbe;
mod nn_core;
mod npz;
mod peers;
mod policy_command;
mod policy_data;
mod precision;
mod probability_request;
mod propensities;
mod pssw;
mod reward_models;
mod seeds;
mod termination;
mod toy;
mod workflow;
