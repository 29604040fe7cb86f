"""Agents: the privileged oracle, baselines and learned FollowNet agents."""
