"""The networks: R-GCN, graph abstractors, Gumbel-softmax messages, the agent policy,
observation tensors, and one decision step of a team (``team``)."""
