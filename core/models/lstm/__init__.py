"""The LSTM trajectory families: `lstm` (history only, the baseline) and the paper's semantic map +
LSTM, `semantic_lstm` and `semantic_lstm_uncertainty` (config.py, net.py, model.py)."""
