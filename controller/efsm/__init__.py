"""The Embedded Flow State Machine: branching-point datasets, the recurrent learner, baselines.

Sequence convention (the chapter's equation 11): branching point t carries the sensory vector
s_t ∈ [0,1]^n_s, the normalised distance d_t = d_{t−1,t} ∈ [0,1] travelled since the previous
branching point, and the decision a_t ∈ {0,1} taken there. A forecaster maps the input
x_t = (s_t, d_t, a_t) and its context to the output y_t = (s_{t+1}, d_{t+1}).
"""
