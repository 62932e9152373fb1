//! Small tasks beyond the paper's, each isolating one way a linear method or the plain
//! objective can fail (see docs/results.md). Wrap each in [`NoisyMixed`](crate::NoisyMixed)
//! with [`NoisyMixed::task`](crate::NoisyMixed::task) to hide its state among noise dimensions.
//!
//! * [`CartPole`]: Gymnasium's CartPole-v1 (four state variables, two actions);
//! * [`VelocityCart`]: the action sets the velocity, the position integrates it (the velocity
//!   has no memory, so slow-feature methods miss it);
//! * [`ChaoticMap`]: `x' = 1 - 2 x^2`, predictable but uncorrelated with `x`, beside an
//!   action-steered coordinate `y` (only a nonlinear predictor finds `x`).
pub mod cartpole;
pub mod chaotic;
pub mod velocity_cart;

pub use cartpole::CartPole;
pub use chaotic::ChaoticMap;
pub use velocity_cart::VelocityCart;
