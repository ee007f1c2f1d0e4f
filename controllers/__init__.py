"""Coordinators for RTHT: prediction models, condensing, QP backends, regulation MPC, closed form."""
