"""Learning: the RBF basis, LSTD-Q, the policy improvements, the interaction
loop and its executors, and the two learners of the paper."""
