"""The seed slides' library: discretisation, Euler angles, motion and sensor models, norm handling.

Reference implementations on numpy arrays, checked against independent oracles in the tests;
the filters in :mod:`..models` run their own fast forms of the same models.
"""
