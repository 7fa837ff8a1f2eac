"""libgait's training side: data collection, autoencoder, PPO, export of weight headers."""
