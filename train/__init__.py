"""PPO training of the Astrobee actor with rsl-rl-lib 2.3.3's ``OnPolicyRunner``."""
