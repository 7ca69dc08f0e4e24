"""Names that become part of a path: a name is one path component, never a path.

A campaign's ``name`` becomes ``campaigns/NAME/``, a case's ``name`` the bag directory
``bags/CASE_LAW_TIME/``. Such files are shared between people, so a name that would climb
out of its folder (``../../etc/evil``), point elsewhere (``/etc/evil``), break a line of
output (control characters) or name nothing is refused in one line that says the rule.
"""

import unicodedata

from quad_ftc.core.config.parse import ConfigError, Field, quote

# UTF-8 bytes of a name. NAME_MAX is 255 bytes, and a name is composed into longer ones:
# CASE_LAW_YYYYmmdd_HHMMSS.logs, CAMPAIGN_FIGURE.png.
MAX_NAME_BYTES = 100
# Unicode categories refused: controls (newline, tab, escape, DEL), format characters
# (bidirectional overrides, zero-width), line and paragraph separators, lone surrogates
# (undecodable command-line bytes).
_REFUSED_CATEGORIES = ('Cc', 'Cf', 'Zl', 'Zp', 'Cs')
SEPARATORS = ('/', '\\')   # '\\': a Windows separator, for files that travel
NAME_RULE = ("a name is not a path: not empty, no '/' or '\\', no '..', not '.', no control "
             f'characters, at most {MAX_NAME_BYTES} UTF-8 bytes; letters, digits, spaces '
             "and other punctuation ('-', '_', '.', '+', ...) are fine")


def name_problem(text):
    """Return why ``text`` is not a safe name (a few words), or None if it is one."""
    if not isinstance(text, str):
        return f'expected a string, got {quote(text)}'
    if not text:
        return 'empty'
    for char in text:
        if unicodedata.category(char) in _REFUSED_CATEGORIES:
            return f'holds the control character U+{ord(char):04X}'
    if text[0] in SEPARATORS or (len(text) > 1 and text[1] == ':' and text[0].isalpha()):
        return 'an absolute path'
    for separator in SEPARATORS:
        if separator in text:
            return f'holds the path separator {separator!r}'
    if '..' in text:
        return "holds '..'"
    if text == '.':
        return "is '.'"
    size = len(text.encode('utf-8'))
    if size > MAX_NAME_BYTES:
        return f'{size} UTF-8 bytes'
    return None


def safe_name(text, where):
    """Return ``text`` if it is a safe name, else raise ConfigError (one line naming ``where``).

    ``where`` names the field, e.g. ``'campaigns/x.yaml: name'``.
    """
    problem = name_problem(text)
    if problem:
        raise ConfigError(f'{where}: {quote(text)}: {problem}; {NAME_RULE}')
    return text


class NameField(Field):
    """A string field whose value becomes part of a path: ``safe_name`` checks it."""

    def __init__(self, **options):
        super().__init__('str', **options)

    def parse(self, value, where, ros_types=False):
        """Return the validated name or raise ConfigError naming ``where`` and the rule."""
        return safe_name(super().parse(value, where, ros_types), where)
