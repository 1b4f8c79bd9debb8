"""Thesis Table 7.1: the 27 names of integrative control, their verdicts and reasons.

Naming convention (derived from §7.3–7.5, and the one this package uses): a name is
``XY`` + ``SC`` (series), ``PP`` (pseudo-parallel) or ``RP`` (real-parallel), where
``X`` and ``Y`` are ``T`` (tailored), ``H`` (heuristic) or ``I`` (interactive) and the
**first letter is the control applied first**:

* series — ``X`` runs on the earlier interval, ``Y`` inherits its kinematic data on the
  next one: "interactive control [...] implemented before tailored control, ITSC, but can
  also be implemented after tailored control (TISC)"; "In TISC, interactive control
  succeeds the tailored control"; "interactive control can be implemented before
  heuristic control, IHSC. It can be implemented after heuristic control as well, HISC";
* pseudo-parallel — ``X`` runs first on the interval and its control points are handed
  to ``Y`` on the same interval: TIPP, "the tailored method could be applied first [...]
  transferred to interactive control"; HIPP, "the heuristic method could be applied
  first"; IHPP, "after the control points have been obtained by applying interactive
  control, and adopting heuristic control in parallel";
* real-parallel — both at once; ``X`` is the reference and ``Y`` the adjustment made with
  it: TIRP, "the results of tailored control provide a reference to the following
  interactive control [...] in real-time".

In the table itself the *column* is the first control and the *row* the second (row
"Tailored control", column "Interactive control" holds ITSC). The section titles of §8.5
("Interactive-Tailored", "Interactive-Heuristic", "Heuristic-Tailored") only name the
pair: §8.5.1's "Interactive-Tailored" experiment is an ITSC (interactive on SFD, tailored
on SFU and GRP), §8.5.2's is a TISC (tailored SFD and SFU loaded, interactive on GRP),
both "Interactive-Heuristic" experiments are HIPP (the heuristic run's points edited)
and "Heuristic-Tailored" is an HTSC (PFHC, then tailored on GRP). The table's "HPP" is
read as HHPP (the diagonal of the pseudo-parallel block).
"""

from __future__ import annotations

from dataclasses import dataclass

LETTERS = {"T": "tailored", "H": "heuristic", "I": "interactive"}
CONTROL_LETTER = {v: k for k, v in LETTERS.items()}
KINDS = {"SC": "series", "PP": "pseudo-parallel", "RP": "real-parallel"}

USEFUL = "High automaticity and controllability"
LACKS = "Lacks controllability"
NA = "Not Applicable"
DESTROYED = "Destroyed controllability"
NOTHING = "Nothing integrated"

#: verdict of every name, as printed in Table 7.1
VERDICTS = {
    "TTSC": NOTHING, "HTSC": LACKS, "ITSC": USEFUL,
    "THSC": LACKS, "HHSC": NOTHING, "IHSC": USEFUL,
    "TISC": USEFUL, "HISC": USEFUL, "IISC": NOTHING,
    "TTPP": NOTHING, "HTPP": NA, "ITPP": DESTROYED,
    "THPP": NA, "HHPP": NOTHING, "IHPP": DESTROYED,
    "TIPP": USEFUL, "HIPP": USEFUL, "IIPP": NOTHING,
    "TTRP": NOTHING, "HTRP": NA, "ITRP": NA,
    "THRP": NA, "HHRP": NOTHING, "IHRP": NA,
    "TIRP": USEFUL, "HIRP": NA, "IIRP": NOTHING,
}

_HT_PARALLEL = ('§7.5: "The parallel control is not suitable for integrating heuristic '
                'control with tailored control. Only series control method is appropriate, '
                'HTSC or THSC."')
_HI_REAL = ('§7.4: "The real-parallel method is not available, because heuristic control is '
            'a closed-loop process. If the real-parallel method is applied, the heuristic '
            'algorithm may be disturbed by the adjustment of interactive control. Finally, '
            'no sequence will be obtained."')

#: why each name the thesis does not use is refused (quotes from §7.3–7.5 and Table 7.1)
REASONS = {
    "HTPP": _HT_PARALLEL, "THPP": _HT_PARALLEL, "HTRP": _HT_PARALLEL, "THRP": _HT_PARALLEL,
    "IHRP": _HI_REAL, "HIRP": _HI_REAL,
    "ITRP": ('Table 7.1 marks ITRP "Not Applicable": §7.3 admits real-parallel control only '
             'as TIRP, where "the results of tailored control provide a reference to the '
             'following interactive control [...] in real-time" or "when applying '
             'interactive control to adjust the control points of one DOF, others DOFs can '
             'apply tailored control simultaneously" (use TIRP).'),
    "ITPP": ('Table 7.1: "Destroyed controllability". Tailored PD control run after the '
             "animator's control points on the same interval replaces them by its own "
             'feedback torques; §7.3 runs the pair the other way: "the tailored method could '
             'be applied first on a certain control interval [...] transferred to '
             'interactive control" (use TIPP).'),
    "IHPP": ('Table 7.1: "Destroyed controllability"; §7.4: "IHPC does not appear to be a '
             'good approach. This is because after the control points have been obtained '
             'by applying interactive control, and adopting heuristic control in parallel '
             'to the same control interval will omit them and could not help in '
             'controlling the motion." (the heuristic search would overwrite the '
             'interactive points; use HIPP).'),
}
for _c, _v in VERDICTS.items():
    if _v == NOTHING:
        REASONS[_c] = (f'Table 7.1: "Nothing integrated" ({LETTERS[_c[0]]} control with '
                       "itself): run it as one interval, not as an integrative recipe.")

#: the recipes the thesis rates useful or applies (§7.3–7.5, §8.5), which jaxbrach runs
RUNNABLE = ("ITSC", "TISC", "TIPP", "TIRP", "IHSC", "HISC", "HIPP", "HTSC", "THSC")


@dataclass(frozen=True)
class Recipe:
    """One name of Table 7.1 decoded (see the module docstring for the convention)."""

    code: str
    first: str     # "tailored" | "heuristic" | "interactive": applied first / the reference
    second: str    # applied second / the adjustment
    kind: str      # "series" | "pseudo-parallel" | "real-parallel"
    verdict: str   # Table 7.1's cell

    @property
    def runnable(self) -> bool:
        return self.code in RUNNABLE


def decode(code: str) -> Recipe:
    """Decode a Table 7.1 name; ``KeyError`` if it is not one of the 27."""
    if code not in VERDICTS:
        raise KeyError(code)
    return Recipe(code=code, first=LETTERS[code[0]], second=LETTERS[code[1]],
                  kind=KINDS[code[2:]], verdict=VERDICTS[code])


def encode(first: str, second: str, kind: str) -> str:
    """The name of ``first`` then ``second`` (control names) in ``kind`` integration."""
    suffix = {v: k for k, v in KINDS.items()}[kind]
    return CONTROL_LETTER[first] + CONTROL_LETTER[second] + suffix


def refusal(code: str) -> str:
    """Why ``code`` is not run: Table 7.1's verdict and the thesis's reason."""
    return f"{code} is refused: {REASONS[code]}"
