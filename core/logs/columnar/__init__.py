"""read_log's fast pass: decode a log's channels into arrays and check the contract on whole arrays.

The reference pass (core.logs.reader) decodes message by message into dataclasses and checks each with
fastjsonschema and core.logs.validate; on a 300 s log that costs several times the bare decode. This
pass collects each channel's messages, decodes them in bulk (json.loads and itemgetter for JSON,
upb's parser and column-wise attribute reads for protobuf), checks every rule of the contract on
the resulting arrays, and returns frames and plans backed by those arrays (core.logs.columnar.store).

It only ever accepts. Its checks are written so that passing them implies passing the reference's,
with the same values; whatever it cannot vouch for — any rule broken, any input outside what it
decodes — raises Undecided, and read_log runs the reference pass, whose rejection (topic, message
index, field) is then the answer. A valid log is therefore read with the same result either way, and a
bad one is rejected with exactly the reference's reason.
"""


class Undecided(Exception):
    """The fast pass cannot vouch for this log; the reference pass decides."""
