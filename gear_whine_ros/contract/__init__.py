"""The contracts that several layers read: the topics (names, types, QoS, fields: the
bag contract) and the error signals (which sensor field each controller minimises)."""
