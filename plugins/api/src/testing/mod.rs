//! The conformance kit: one call per trait checks the contracts every implementation
//! must keep. Plugin authors call these from their own tests:
//!
//! ```ignore
//! #[test]
//! fn conforms() {
//!     ebpilco_api::testing::check_plant(Box::new(MyPlant::default()));
//! }
//! ```
//!
//! The checks panic with a description of the first violated contract, like `assert!`.

mod cost;
mod model;
mod numeric;
mod objective;
mod plant;
mod policy;
mod stage;
mod trajectory;

pub use cost::check_cost;
pub use model::check_dynamics_model;
pub use numeric::{rel_error, richardson};
pub use objective::check_objective;
pub use plant::check_plant;
pub use policy::check_policy;
pub use stage::{StageSetup, check_stage};
pub use trajectory::check_trajectory_optimizer;
