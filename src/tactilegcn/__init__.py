"""TactileGCN: grasp-stability prediction from BioTac SP tactile graphs."""

__version__ = "0.1.0"
