"""MDP terms as small pure functions of the robots' state: observations, rewards, terminations."""
