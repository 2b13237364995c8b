"""Fill any ROS 2 message with distinctive non-default values, recursively, for round-trip tests."""
import importlib
import re

_NUMERIC = {'boolean': True, 'octet': b'\x07', 'char': 'c', 'float': 1.5, 'double': -2.25, 'int8': -3,
            'uint8': 7, 'int16': -300, 'uint16': 600, 'int32': -70000, 'uint32': 80000, 'int64': -2 ** 40,
            'uint64': 2 ** 41, 'byte': b'\x05'}


def _message_class(type_name: str):
    package, name = type_name.split('/')
    for namespace in ('msg', 'srv', 'action'):
        try:
            module = importlib.import_module(f'{package}.{namespace}')
        except ImportError:
            continue
        if hasattr(module, name):
            return getattr(module, name)
    raise LookupError(type_name)


def _value(type_text: str, depth: int):
    sequence = re.match(r'sequence<(.+?)(, \d+)?>$', type_text) or re.match(r'(.+)\[(\d+)\]$', type_text)
    if sequence:
        inner = sequence.group(1)
        count = int(sequence.group(2).strip(', ')) if sequence.group(2) else 2
        if inner == 'uint8' or inner == 'octet':
            return bytes(range(1, count + 1)) if inner == 'octet' else [1, 2, 3][:count] * 1
        return [_value(inner, depth) for _ in range(count)]
    if type_text.startswith('string') or type_text.startswith('wstring'):
        return f'text{depth}'
    if type_text in _NUMERIC:
        return _NUMERIC[type_text]
    return filled(_message_class(type_text)(), depth + 1)


def filled(message, depth: int = 0):
    """Return ``message`` with every field set to a non-default value."""
    for field, type_text in message.get_fields_and_field_types().items():
        if depth > 6:
            break
        setattr(message, field, _value(type_text, depth))
    return message
