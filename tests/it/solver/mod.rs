//! The solver against independent truth: accuracy against the reference table, Monte Carlo and
//! the Cramér-Rao bound ([`accuracy`]), the generalised least squares under drift and the Fisher
//! figures ([`drift`]) on captures synthesised from the simulator's sensor model ([`synth`]).

mod accuracy;
pub mod drift;
pub mod synth;
