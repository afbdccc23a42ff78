"""Policy networks in evorobotpy's flat parameter layout, one registry of architectures."""

from evoseed.policies.networks import (
    ARCHITECTURES,
    LSTM,
    FeedForward,
    Network,
    Recurrent,
    make_network,
    policy_from_config,
)

__all__ = ["ARCHITECTURES", "LSTM", "FeedForward", "Network", "Recurrent", "make_network", "policy_from_config"]
