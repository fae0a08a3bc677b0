//! The staged-thread pipeline: source -> acquisition -> tracking -> differencing -> EKF -> sinks, each
//! stage on its own thread joined by bounded channels. (Being built: issue 7.)
