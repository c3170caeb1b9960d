//! `QGC WPL 110` text: the reader ([`parse_wpl`]) and the writer ([`to_wpl`]).
//!
//! The format MAVProxy's `mavwp.py` and ArduPilot's tools use (`.waypoints` files): the
//! header line [`WPL_HEADER`], then one row per mission slot, row 0 being home (dropped on
//! reading and written from a [`HomePosition`], as the [module doc](super) explains).
//!
//! - Rows are tab- or space-separated, 12 columns `index current frame command p1 p2 p3 p4
//!   x y z autocontinue`; x/y in degrees. Blank lines and lines starting with `#` are
//!   skipped (mavwp keeps `#` lines as comments).
//! - Rows are numbered in file order, as mavwp does: an index column that does not count 0, 1,
//!   2, ... (a row deleted by hand, rows pasted together) is renumbered, with a warning naming
//!   the line, because a DO_JUMP target then means the renumbered row.
//! - Every bad row is reported ([`parse_wpl_all`]), not only the first.
//! - A DO_JUMP to row 0 is refused: row 0 is home, not a mission item.
//! - Errors name the 1-based line.

use super::{
    FileFormat, HomePosition, Location, MissionFile, ParseError, ParseReason, at, file_to_int,
    jump_param_out, without_bom,
};
use crate::mission::item::{MissionItem, cmd, frame, has_location};

/// First line of the text format.
pub const WPL_HEADER: &str = "QGC WPL 110";

/// Parse `QGC WPL 110` text. Row 0 is home; the other rows are the mission. The first error
/// only; [`parse_wpl_all`] gives every one.
pub fn parse_wpl(text: &str) -> Result<MissionFile, ParseError> {
    parse_wpl_all(text).map_err(|mut errors| errors.swap_remove(0))
}

/// Parse `QGC WPL 110` text, reporting every bad row. Rows whose index column does not count
/// 0, 1, 2, ... are renumbered in file order, as MAVProxy's `wp load` does, with a warning
/// ([`MissionFile::warnings`]).
pub fn parse_wpl_all(text: &str) -> Result<MissionFile, Vec<ParseError>> {
    let mut lines = without_bom(text)
        .lines()
        .enumerate()
        .map(|(i, line)| (i + 1, line));
    let header = lines.next().map_or("", |(_, line)| line.trim());
    if header != WPL_HEADER {
        return Err(vec![at(
            Location::Line(1),
            ParseReason::BadHeader {
                found: header.to_owned(),
            },
        )]);
    }
    let mut file = MissionFile {
        format: FileFormat::QgcWpl,
        home: None,
        items: Vec::new(),
        sources: Vec::new(),
        fence: Vec::new(),
        warnings: Vec::new(),
    };
    let mut errors = Vec::new();
    let mut rows = 0usize;
    for (number, line) in lines {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let location = Location::Line(number);
        let row = match parse_row(line, rows) {
            Ok(row) => row,
            Err(reason) => {
                errors.push(at(location, reason));
                // A bad row still takes its place: the rows after it keep their numbers.
                rows += 1;
                continue;
            }
        };
        if usize::from(row.index) != rows {
            file.warnings.push(format!(
                "{location}: row index {}, renumbered {rows} (rows are taken in file order, as \
                 MAVProxy's wp load does; DO_JUMP targets are row numbers after renumbering)",
                row.index
            ));
        }
        if rows == 0 {
            file.home = Some(HomePosition {
                latitude_deg: row.x,
                longitude_deg: row.y,
                altitude_m: f64::from(row.item.z),
            });
        } else {
            match row.into_item() {
                Ok(item) => {
                    file.items.push(item);
                    file.sources.push(location);
                }
                Err(reason) => errors.push(at(location, reason)),
            }
        }
        rows += 1;
    }
    if errors.is_empty() {
        Ok(file)
    } else {
        Err(errors)
    }
}

/// One WPL row: the item with x/y still in file units, and the index column as written.
struct Row {
    index: u16,
    item: MissionItem,
    x: f64,
    y: f64,
}

/// One row, to be row number `row` of the file (its index column may say otherwise).
fn parse_row(line: &str, row: usize) -> Result<Row, ParseReason> {
    let columns: Vec<&str> = line.split_whitespace().collect();
    if columns.len() != 12 {
        return Err(ParseReason::ColumnCount {
            found: columns.len(),
        });
    }
    let text = |column: usize| columns[column];
    let number = |column: usize, name, expected| ParseReason::Number {
        column,
        name,
        text: text(column).to_owned(),
        expected,
    };
    let integer = |column, name| {
        text(column)
            .parse::<u16>()
            .map_err(|_| number(column, name, "an integer 0..=65535"))
    };
    let flag = |column, name| match text(column) {
        "0" => Ok(false),
        "1" => Ok(true),
        _ => Err(number(column, name, "0 or 1")),
    };
    let float = |column, name| {
        text(column)
            .parse::<f32>()
            .map_err(|_| number(column, name, "a number"))
    };
    let double = |column, name| {
        text(column)
            .parse::<f64>()
            .map_err(|_| number(column, name, "a number"))
    };
    let index = integer(0, "index")?;
    let frame = text(2)
        .parse::<u8>()
        .map_err(|_| number(2, "frame", "an integer 0..=255"))?;
    Ok(Row {
        index,
        item: MissionItem {
            seq: u16::try_from(row.saturating_sub(1)).unwrap_or(u16::MAX),
            current: flag(1, "current")?,
            frame,
            command: integer(3, "command")?,
            param1: float(4, "param1")?,
            param2: float(5, "param2")?,
            param3: float(6, "param3")?,
            param4: float(7, "param4")?,
            x: 0,
            y: 0,
            z: float(10, "z")?,
            autocontinue: flag(11, "autocontinue")?,
        },
        x: double(8, "x")?,
        y: double(9, "y")?,
    })
}

impl Row {
    /// The mission item of a row after home: x/y to `MISSION_ITEM_INT` units, DO_JUMP
    /// target from row number to item number.
    fn into_item(self) -> Result<MissionItem, ParseReason> {
        let mut item = self.item;
        let location = has_location(item.command);
        item.x = file_to_int(self.x, location, "x")?;
        item.y = file_to_int(self.y, location, "y")?;
        if item.command == cmd::DO_JUMP {
            if item.param1 == 0.0 {
                return Err(ParseReason::JumpToHome);
            }
            item.param1 -= 1.0;
        }
        Ok(item)
    }
}

/// Render `items` (a mission numbered from 0) as `QGC WPL 110`, with `home` as row 0.
pub fn to_wpl(items: &[MissionItem], home: &HomePosition) -> String {
    let mut text = format!("{WPL_HEADER}\n");
    text += &format!(
        "0\t0\t{}\t{}\t0\t0\t0\t0\t{:.7}\t{:.7}\t{}\t1\n",
        frame::GLOBAL,
        cmd::NAV_WAYPOINT,
        home.latitude_deg,
        home.longitude_deg,
        home.altitude_m
    );
    for (index, item) in items.iter().enumerate() {
        let location = has_location(item.command);
        let param1 = jump_param_out(item);
        text += &format!(
            "{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\n",
            index + 1,
            u8::from(item.current),
            item.frame,
            item.command,
            param1,
            item.param2,
            item.param3,
            item.param4,
            int_to_wpl(item.x, location),
            int_to_wpl(item.y, location),
            item.z,
            u8::from(item.autocontinue)
        );
    }
    text
}

fn int_to_wpl(value: i32, location: bool) -> String {
    match (location, value) {
        (true, i32::MAX) => "NaN".to_owned(),
        (true, value) => format!("{:.7}", f64::from(value) / 1e7),
        (false, value) => value.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::super::parse;
    use super::super::test_fixtures::{home, mixed_items, same};
    use super::*;

    #[test]
    fn wpl_round_trip() {
        let items = mixed_items();
        let text = to_wpl(&items, &home());
        let file = parse(&text).unwrap();
        assert_eq!(file.format, FileFormat::QgcWpl);
        assert!(same(&file.items, &items), "{text}");
        assert!(file.items[0].current);
        assert_eq!(file.home, Some(home()));
        assert_eq!(
            file.sources,
            vec![
                Location::Line(3),
                Location::Line(4),
                Location::Line(5),
                Location::Line(6)
            ]
        );
    }

    #[test]
    fn wpl_home_row_and_jump_numbering() {
        // As ArduPilot files have it: home in row 0, DO_JUMP to row 1 = mission item 0.
        let text = "QGC WPL 110\n\
            0\t1\t0\t16\t0\t0\t0\t0\t-35.363262\t149.165237\t584.090000\t1\n\
            1\t0\t3\t22\t0\t0\t0\t0\t-35.3632\t149.1652\t20.0\t1\n\
            2 0 3 16 5 0 0 0 -35.3640 149.1660 30.0 1\n\
            \n\
            # back to the takeoff, 3 times\n\
            3\t0\t0\t177\t1\t3\t0\t0\t0\t0\t0\t1\n";
        let file = parse_wpl(text).unwrap();
        let home = file.home.unwrap();
        assert_eq!(home.altitude_m, f64::from(584.09f32));
        assert_eq!(file.items.len(), 3);
        assert_eq!(
            file.items.iter().map(|i| i.seq).collect::<Vec<_>>(),
            vec![0, 1, 2]
        );
        assert_eq!(file.items[0].x, -353_632_000);
        assert_eq!(file.items[2].param1, 0.0);
        assert_eq!(file.items[2].param2, 3.0);
        assert_eq!(file.sources[2], Location::Line(7));
    }

    #[test]
    fn wpl_errors_name_the_line() {
        let header_only = parse_wpl("QGC WPL 100\n").unwrap_err();
        assert_eq!(header_only.location, Some(Location::Line(1)));
        assert!(matches!(header_only.reason, ParseReason::BadHeader { .. }));

        let home = "0\t0\t0\t16\t0\t0\t0\t0\t0\t0\t10\t1\n";
        let short = format!("QGC WPL 110\n{home}1\t0\t0\t16\t0\t0\t0\t0\t0\t0\t1\n");
        let error = parse_wpl(&short).unwrap_err();
        assert_eq!(error.location, Some(Location::Line(3)));
        assert_eq!(error.reason, ParseReason::ColumnCount { found: 11 });

        let bad_number = format!("QGC WPL 110\n{home}1\t0\t0\t16\t0\t0\t0\t0\t0\t0\t1O0\t1\n");
        let error = parse_wpl(&bad_number).unwrap_err();
        assert_eq!(error.location, Some(Location::Line(3)));
        assert!(matches!(
            error.reason,
            ParseReason::Number { column: 10, .. }
        ));
        assert!(
            error
                .to_string()
                .starts_with("line 3: column 10 (z): \"1O0\""),
            "{error}"
        );

        // A gap in the row numbers: renumbered, as MAVProxy does, with a warning.
        let skipped = format!("QGC WPL 110\n{home}2\t0\t0\t16\t0\t0\t0\t0\t0\t0\t100\t1\n");
        let file = parse_wpl(&skipped).unwrap();
        assert_eq!(file.items.len(), 1);
        assert_eq!(file.items[0].seq, 0);
        assert_eq!(file.warnings.len(), 1, "{:?}", file.warnings);
        assert!(
            file.warnings[0].starts_with("line 3: row index 2, renumbered 1"),
            "{}",
            file.warnings[0]
        );

        // Every bad row is reported, not only the first.
        let two_bad = format!(
            "QGC WPL 110\n{home}1\t0\t0\t16\t0\t0\t0\t0\t0\t0\t1O0\t1\n\
             2\t0\t0\t16\t0\t0\t0\n3\t0\t0\t16\t0\t0\t0\t0\t0\t0\t100\t1\n"
        );
        let errors = parse_wpl_all(&two_bad).unwrap_err();
        assert_eq!(
            errors.iter().map(|e| e.location).collect::<Vec<_>>(),
            vec![Some(Location::Line(3)), Some(Location::Line(4))]
        );

        let jump_home = format!("QGC WPL 110\n{home}1\t0\t0\t177\t0\t1\t0\t0\t0\t0\t0\t1\n");
        assert_eq!(
            parse_wpl(&jump_home).unwrap_err().reason,
            ParseReason::JumpToHome
        );

        let flag = format!("QGC WPL 110\n{home}1\t2\t0\t16\t0\t0\t0\t0\t0\t0\t0\t1\n");
        assert!(matches!(
            parse_wpl(&flag).unwrap_err().reason,
            ParseReason::Number { column: 1, .. }
        ));

        let far = format!("QGC WPL 110\n{home}1\t0\t0\t16\t0\t0\t0\t0\t500\t0\t0\t1\n");
        assert!(matches!(
            parse_wpl(&far).unwrap_err().reason,
            ParseReason::OutOfRange { field: "x", .. }
        ));
    }

    #[test]
    fn wpl_with_only_a_header_is_an_empty_mission() {
        let file = parse_wpl("QGC WPL 110\n").unwrap();
        assert!(file.items.is_empty() && file.home.is_none());
    }
}
