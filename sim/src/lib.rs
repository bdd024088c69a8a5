//! Anatomy, muscles, the five-step planner and the rapier twin (filled by the twin and planner issues).
