//! Constitutive models as pure functions (to be implemented).
