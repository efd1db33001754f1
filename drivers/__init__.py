"""Driver interfaces and backends (installed as ``harvest_bt.drivers``)."""
