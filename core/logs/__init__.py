"""The drive-log contract: domain types, MCAP reading (JSON and protobuf) and writing."""
