"""Learned planners: the paper's Q-networks (DQN, DDQN, DRQN), replay, learner, actors.

Pure torch + numpy. Acting (`actor`) and learning (`learner`) are separate objects
that exchange only weights, so actors can move to other processes.
"""
