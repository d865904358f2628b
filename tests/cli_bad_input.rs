//! Every command given a missing, unreadable or malformed file answers with one line that
//! names the file and the problem, and exits 1 (bad data) or 2 (usage); it never panics.

use std::fs;
use std::path::{Path, PathBuf};

use assert_cmd::Command;

fn sous() -> Command {
    Command::cargo_bin("sous").unwrap()
}

struct Case {
    name: &'static str,
    args: Vec<String>,
    /// Text the one-line error must contain (the file name and the problem).
    expect: Vec<String>,
    code: i32,
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    if let Some(parent) = p.parent() {
        fs::create_dir_all(parent).unwrap();
    }
    fs::write(&p, text).unwrap();
    p
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

const VERB_HEADER: &str = "id,key,instances,category\n";
const EPIC_HEADER: &str = "narration_id,participant_id,video_id,narration_timestamp,start_timestamp,stop_timestamp,start_frame,stop_frame,narration,verb,verb_class,noun,noun_class,all_nouns,all_noun_classes\n";
const EPIC_ROW: &str = "P01_1_0,P01,P01_1,00:00:01.00,00:00:01.00,00:00:02.00,60,120,take plate,take,0,plate,2,['plate'],[2]\n";
const LESSON: &str = r#"{"format": "sous.lesson/1", "segments": [{"start_secs": 0, "end_secs": 2, "steps": [{"step": "take bowl"}]}]}"#;

fn epic_dir(root: &Path, name: &str, verbs: &str, nouns: &str) -> PathBuf {
    let dir = root.join(name);
    write(&dir, "EPIC_100_verb_classes.csv", verbs);
    write(&dir, "EPIC_100_noun_classes.csv", nouns);
    dir
}

fn cases(root: &Path) -> Vec<Case> {
    let mut cases = Vec::new();
    let mut add = |name: &'static str, args: Vec<String>, expect: &[&str], code: i32| {
        cases.push(Case {
            name,
            args,
            expect: expect.iter().map(|e| e.to_string()).collect(),
            code,
        });
    };
    let good_nouns = format!(
        "{VERB_HEADER}0,tap,\"['tap']\",appliances\n2,plate,\"['plate']\",crockery\n7,bowl,\"['bowl']\",crockery\n"
    );
    let good_verbs = format!("{VERB_HEADER}0,take,\"['take', 'pick-up']\",retrieve\n");

    // Vocabulary CSVs.
    let missing = root.join("no-such-dir");
    add(
        "vocab dir missing",
        vec![
            "vocab".into(),
            "stats".into(),
            "--epic-dir".into(),
            s(&missing),
        ],
        &["no-such-dir", "EPIC_100_verb_classes.csv", "cannot read"],
        1,
    );
    let d = epic_dir(root, "v1", "id,key\n0,take\n", &good_nouns);
    add(
        "vocab missing column",
        vec!["vocab".into(), "stats".into(), "--epic-dir".into(), s(&d)],
        &[
            "EPIC_100_verb_classes.csv",
            "line 1",
            "missing column 'instances'",
        ],
        1,
    );
    let d = epic_dir(
        root,
        "v2",
        &format!("{VERB_HEADER}0,take,\"['take', 'grab'\",retrieve\n"),
        &good_nouns,
    );
    add(
        "vocab bad instances",
        vec!["vocab".into(), "stats".into(), "--epic-dir".into(), s(&d)],
        &["EPIC_100_verb_classes.csv", "line 2", "instances"],
        1,
    );
    let d = epic_dir(
        root,
        "v3",
        &format!("{VERB_HEADER}zero,take,\"['take']\",retrieve\n"),
        &good_nouns,
    );
    add(
        "vocab bad id",
        vec!["vocab".into(), "stats".into(), "--epic-dir".into(), s(&d)],
        &["EPIC_100_verb_classes.csv", "line 2", "not a whole number"],
        1,
    );
    let d = epic_dir(
        root,
        "v4",
        &good_verbs,
        &format!("{VERB_HEADER}0,tap,\"['tap']\",a\n0,pan,\"['pan']\",b\n"),
    );
    add(
        "vocab duplicate id",
        vec!["vocab".into(), "stats".into(), "--epic-dir".into(), s(&d)],
        &[
            "EPIC_100_noun_classes.csv",
            "line 3",
            "id: noun id 0 is already used on line 2",
        ],
        1,
    );
    let d = epic_dir(root, "v5", &good_verbs, VERB_HEADER);
    add(
        "vocab empty",
        vec!["vocab".into(), "stats".into(), "--epic-dir".into(), s(&d)],
        &["EPIC_100_noun_classes.csv", "no noun classes"],
        1,
    );
    let d = root.join("v6");
    fs::create_dir_all(&d).unwrap();
    fs::write(d.join("EPIC_100_verb_classes.csv"), [0xff, 0xfe, 0x00]).unwrap();
    fs::write(d.join("EPIC_100_noun_classes.csv"), &good_nouns).unwrap();
    add(
        "vocab binary",
        vec!["vocab".into(), "stats".into(), "--epic-dir".into(), s(&d)],
        &["EPIC_100_verb_classes.csv", "not UTF-8"],
        1,
    );
    add(
        "vocab unknown word",
        vec!["vocab".into(), "lookup".into(), "bowel".into()],
        &["unknown word 'bowel'", "did you mean bowl"],
        1,
    );

    // Lessons.
    add(
        "lesson missing",
        vec!["lesson".into(), "info".into(), s(&root.join("nowhere"))],
        &["nowhere", "no such lesson"],
        1,
    );
    let empty_dir = root.join("empty-lesson");
    fs::create_dir_all(&empty_dir).unwrap();
    add(
        "lesson folder without lesson.json",
        vec!["lesson".into(), "info".into(), s(&empty_dir)],
        &["empty-lesson", "no lesson.json"],
        1,
    );
    let p = write(root, "l1/lesson.json", "{\"format\": \"sous.lesson/1\",");
    add(
        "lesson truncated",
        vec!["lesson".into(), "info".into(), s(&p)],
        &["l1/lesson.json", "EOF"],
        1,
    );
    let p = write(
        root,
        "l2/lesson.json",
        &LESSON.replace("sous.lesson/1", "sous.lesson/7"),
    );
    add(
        "lesson wrong version",
        vec!["lesson".into(), "info".into(), s(&p)],
        &["l2/lesson.json", "format", "sous.lesson/7"],
        1,
    );
    let p = write(
        root,
        "l3/lesson.json",
        &LESSON.replace("\"end_secs\": 2", "\"end_secs\": -2"),
    );
    add(
        "lesson end before start",
        vec!["lesson".into(), "info".into(), s(&p)],
        &["l3/lesson.json", "segments[0].end_secs"],
        1,
    );
    let p = write(
        root,
        "l4/lesson.json",
        &LESSON.replace("take bowl", "take bowel"),
    );
    add(
        "lesson unknown noun",
        vec!["lesson".into(), "info".into(), s(&p)],
        &[
            "l4/lesson.json",
            "segments[0].steps[0].step",
            "unknown noun 'bowel'",
        ],
        1,
    );
    let p = write(
        root,
        "l5/lesson.json",
        &LESSON.replace("\"start_secs\": 0", "\"start_secs\": \"zero\""),
    );
    add(
        "lesson wrong type",
        vec!["lesson".into(), "info".into(), s(&p)],
        &["l5/lesson.json", "segments[0].start_secs", "invalid type"],
        1,
    );
    let p = write(
        root,
        "l6/lesson.json",
        &LESSON.replace("\"format\"", "\"subtitles\": \"missing.srt\", \"format\""),
    );
    add(
        "lesson subtitles missing",
        vec!["lesson".into(), "info".into(), s(&p)],
        &["l6/lesson.json", "missing.srt", "cannot read"],
        1,
    );
    write(
        root,
        "l7/subs.srt",
        "1\n00:00:01,000 --> 00:00:0x,000\nhello\n",
    );
    let p = write(
        root,
        "l7/lesson.json",
        &LESSON.replace("\"format\"", "\"subtitles\": \"subs.srt\", \"format\""),
    );
    add(
        "lesson subtitles malformed",
        vec!["lesson".into(), "info".into(), s(&p)],
        &["subs.srt", "line 2", "bad timestamp"],
        1,
    );
    let p = write(
        root,
        "l8/lesson.json",
        &LESSON.replace(
            "{\"step\": \"take bowl\"}",
            "{\"step\": \"take bowl\", \"provenance\": \"generated\"}",
        ),
    );
    add(
        "lesson generated without model",
        vec!["lesson".into(), "info".into(), s(&p)],
        &["l8/lesson.json", "segments[0].steps[0].model"],
        1,
    );

    // Subtitles.
    let p = write(root, "a.srt", "1\n00:00:01,000 -> 00:00:02,000\nhi\n");
    add(
        "srt bad arrow",
        vec!["subtitles".into(), s(&p)],
        &["a.srt", "line 2"],
        1,
    );
    let p = write(root, "b.srt", "1\n00:00:03,000 --> 00:00:02,000\nhi\n");
    add(
        "srt end before start",
        vec!["subtitles".into(), s(&p)],
        &["b.srt", "line 2", "before it starts"],
        1,
    );
    let p = write(
        root,
        "c.srt",
        "1\n00:00:01,000 --> 00:00:02,000\nhi\n\nthis is not a cue\n",
    );
    add(
        "srt stray text",
        vec!["subtitles".into(), s(&p)],
        &["c.srt", "line 5"],
        1,
    );
    let p = write(root, "d.vtt", "00:01.000 --> 00:02.000\nhi\n");
    add(
        "vtt no header",
        vec!["subtitles".into(), s(&p)],
        &["d.vtt", "line 1", "WEBVTT"],
        1,
    );
    let p = write(root, "e.vtt", "WEBVTT\n\n00:01.000 --> 00:61.000\nhi\n");
    add(
        "vtt bad seconds",
        vec!["subtitles".into(), s(&p)],
        &["e.vtt", "line 3", "bad timestamp"],
        1,
    );
    add(
        "subtitles missing",
        vec!["subtitles".into(), s(&root.join("none.srt"))],
        &["none.srt", "cannot read"],
        1,
    );
    let p = write(root, "f.srt", "1\n00:00:01,000 --> 00:00:02,000\nhi\n");
    add(
        "subtitles --to without --out",
        vec!["subtitles".into(), s(&p), "--to".into(), "vtt".into()],
        &["--out"],
        2,
    );

    // EPIC annotation CSVs.
    let e = root.join("epic.csv");
    fs::write(
        &e,
        format!(
            "{EPIC_HEADER}{EPIC_ROW}{}",
            EPIC_ROW.replace("60,120", "sixty,120")
        ),
    )
    .unwrap();
    add(
        "epic bad frame",
        vec![
            "data".into(),
            "epic".into(),
            "--csv".into(),
            s(&e),
            "--jsonl".into(),
            s(&root.join("o.jsonl")),
        ],
        &["epic.csv", "line 3", "start_frame"],
        1,
    );
    let e2 = root.join("epic2.csv");
    fs::write(
        &e2,
        format!(
            "{EPIC_HEADER}{}",
            EPIC_ROW.replace("['plate'],[2]\n", "\"['plate', 'x']\",\"[2, 9999]\"\n")
        ),
    )
    .unwrap();
    add(
        "epic unknown noun class",
        vec![
            "data".into(),
            "epic".into(),
            "--csv".into(),
            s(&e2),
            "--jsonl".into(),
            s(&root.join("o.jsonl")),
        ],
        &["epic2.csv", "line 2", "all_noun_classes", "9999"],
        1,
    );
    let e3 = root.join("epic3.csv");
    fs::write(&e3, "narration_id,video_id,narration\nx,y,z\n").unwrap();
    add(
        "epic wrong layout",
        vec![
            "data".into(),
            "epic".into(),
            "--csv".into(),
            s(&e3),
            "--jsonl".into(),
            s(&root.join("o.jsonl")),
        ],
        &["epic3.csv", "missing column"],
        1,
    );
    let e4 = root.join("epic4.csv");
    fs::write(
        &e4,
        format!(
            "{EPIC_HEADER}{}",
            EPIC_ROW.replace("00:00:02.00,60", "00:00:0.2.00,60")
        ),
    )
    .unwrap();
    add(
        "epic bad timestamp",
        vec![
            "data".into(),
            "epic".into(),
            "--csv".into(),
            s(&e4),
            "--jsonl".into(),
            s(&root.join("o.jsonl")),
        ],
        &["epic4.csv", "line 2", "stop_timestamp"],
        1,
    );
    // EPIC CSVs into a new lesson: every problem names the file, the line and the column.
    let import = |name: &str, text: String| -> Vec<String> {
        let csv = write(root, name, &text);
        vec![
            "lesson".into(),
            "import".into(),
            s(&csv),
            "--format".into(),
            "epic-csv".into(),
            "--out".into(),
            s(&root.join(format!("imported-{name}"))),
        ]
    };
    add(
        "import: unknown verb class id",
        import(
            "i1.csv",
            format!(
                "{EPIC_HEADER}{}",
                EPIC_ROW.replace("take,0,plate", "take,500,plate")
            ),
        ),
        &["i1.csv", "line 2", "verb_class 500", "ids 0 to 96"],
        1,
    );
    add(
        "import: a class id that disagrees with its key",
        import(
            "i2.csv",
            format!(
                "{EPIC_HEADER}{}",
                EPIC_ROW.replace("take,0,plate", "wash,0,plate")
            ),
        ),
        &[
            "i2.csv",
            "line 2",
            "verb: 'wash' is the verb class 2 (wash)",
            "class id is 0 (take)",
        ],
        1,
    );
    add(
        "import: a noun that disagrees with its class",
        import(
            "i3.csv",
            format!(
                "{EPIC_HEADER}{}",
                EPIC_ROW.replace("['plate'],[2]", "['bowl'],[2]")
            ),
        ),
        &["i3.csv", "line 2", "all_nouns", "'bowl'", "(plate)"],
        1,
    );
    add(
        "import: all_nouns and all_noun_classes of different lengths",
        import(
            "i4.csv",
            format!(
                "{EPIC_HEADER}{}",
                EPIC_ROW.replace("['plate'],[2]", "\"['plate', 'bowl']\",[2]")
            ),
        ),
        &[
            "i4.csv",
            "line 2",
            "all_nouns has 2 nouns but all_noun_classes 1",
        ],
        1,
    );
    add(
        "import: a missing column",
        import(
            "i5.csv",
            format!(
                "{}\n{}",
                EPIC_HEADER.trim_end().replace(",all_noun_classes", ""),
                EPIC_ROW.replace(",[2]", "")
            ),
        ),
        &["i5.csv", "line 1", "missing column 'all_noun_classes'"],
        1,
    );
    let video = root
        .parent()
        .map(|_| Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/lessons/cereal/cereal.mp4"))
        .unwrap();
    let mut past = import(
        "i6.csv",
        format!(
            "{EPIC_HEADER}{}",
            EPIC_ROW
                .replace("P01_1", "cereal")
                .replace("00:00:02.00,60,120", "00:00:02.00,60,999999")
        ),
    );
    past.extend(["--video".into(), s(&video)]);
    add(
        "import: frames past the video's end",
        past,
        &[
            "i6.csv",
            "line 2",
            "stop_frame 999999 is past the end of the video",
        ],
        1,
    );
    add(
        "import: two videos and none chosen",
        import(
            "i7.csv",
            format!(
                "{EPIC_HEADER}{EPIC_ROW}{}",
                EPIC_ROW.replace("P01_1", "P02_1")
            ),
        ),
        &["i7.csv", "holds 2 videos", "P01_1, P02_1"],
        1,
    );
    add(
        "import: unknown provenance in sous's columns",
        import(
            "i8.csv",
            format!(
                "{},segment,provenance\n{},0,typed\n",
                EPIC_HEADER.trim_end(),
                EPIC_ROW.trim_end()
            ),
        ),
        &["i8.csv", "line 2", "provenance 'typed'"],
        1,
    );
    add(
        "epic zero clip steps",
        vec![
            "data".into(),
            "epic".into(),
            "--csv".into(),
            s(&e),
            "--clip-steps".into(),
            "0".into(),
            "--jsonl".into(),
            s(&root.join("o.jsonl")),
        ],
        &["clip-steps"],
        2,
    );

    // YouCookII JSON.
    let y = write(
        root,
        "yc.json",
        r#"{"database": {"v1": {"subset": "training", "annotations": [{"segment": [5], "id": 0, "sentence": "crack an egg"}]}}}"#,
    );
    add(
        "youcook short segment",
        vec![
            "data".into(),
            "youcook".into(),
            "--json".into(),
            s(&y),
            "--jsonl".into(),
            s(&root.join("o.jsonl")),
        ],
        &["yc.json", "database.v1.annotations[0].segment"],
        1,
    );
    let y2 = write(root, "yc2.json", r#"{"db": {}}"#);
    add(
        "youcook no database",
        vec![
            "data".into(),
            "youcook".into(),
            "--json".into(),
            s(&y2),
            "--jsonl".into(),
            s(&root.join("o.jsonl")),
        ],
        &["yc2.json", "database"],
        1,
    );
    let y3 = write(root, "yc3.json", "[1, 2");
    add(
        "youcook not json",
        vec![
            "data".into(),
            "youcook".into(),
            "--json".into(),
            s(&y3),
            "--jsonl".into(),
            s(&root.join("o.jsonl")),
        ],
        &["yc3.json"],
        1,
    );

    // Metrics files.
    let hyp = write(root, "hyp.txt", "take bowl\ntake plate\n");
    let r_short = write(root, "ref_short.txt", "take bowl\n");
    add(
        "metrics line count",
        vec![
            "metrics".into(),
            "--hyp".into(),
            s(&hyp),
            "--ref".into(),
            s(&r_short),
        ],
        &["ref_short.txt", "has 1 lines", "hyp.txt"],
        1,
    );
    let r_empty = write(root, "ref_empty.txt", "take bowl\n \n");
    add(
        "metrics empty line",
        vec![
            "metrics".into(),
            "--hyp".into(),
            s(&hyp),
            "--ref".into(),
            s(&r_empty),
        ],
        &["ref_empty.txt", "line 2", "empty line"],
        1,
    );
    let r_unknown = write(root, "ref_unknown.txt", "take bowl\ntake plait\n");
    add(
        "metrics unknown word",
        vec![
            "metrics".into(),
            "--hyp".into(),
            s(&hyp),
            "--ref".into(),
            s(&r_unknown),
        ],
        &["ref_unknown.txt", "line 2", "unknown noun 'plait'"],
        1,
    );
    add(
        "metrics missing hyp",
        vec![
            "metrics".into(),
            "--hyp".into(),
            s(&root.join("nohyp.txt")),
            "--ref".into(),
            s(&hyp),
        ],
        &["nohyp.txt", "cannot read"],
        1,
    );
    add(
        "metrics no ref",
        vec!["metrics".into(), "--hyp".into(), s(&hyp)],
        &["--ref"],
        2,
    );
    let r_noun = write(root, "ref_verbonly.txt", "take bowl\ntake\n");
    add(
        "metrics step without noun",
        vec![
            "metrics".into(),
            "--hyp".into(),
            s(&hyp),
            "--ref".into(),
            s(&r_noun),
        ],
        &["ref_verbonly.txt", "line 2", "no noun"],
        1,
    );
    add(
        "metrics missing jar",
        vec![
            "metrics".into(),
            "--hyp".into(),
            s(&hyp),
            "--ref".into(),
            s(&hyp),
            "--meteor-jar".into(),
            s(&root.join("meteor.jar")),
        ],
        &["meteor.jar"],
        1,
    );
    let empty = write(root, "empty.txt", "");
    add(
        "metrics empty file",
        vec![
            "metrics".into(),
            "--hyp".into(),
            s(&empty),
            "--ref".into(),
            s(&hyp),
        ],
        &["empty.txt", "no lines"],
        1,
    );

    // DMP demonstrations and files.
    let out_json = s(&root.join("dmp.json"));
    let demo_nan = write(root, "demo_nan.csv", "t,x\n0,0\n0.5,NaN\n1,1\n");
    add(
        "dmp demo NaN",
        vec![
            "dmp".into(),
            "fit".into(),
            "--demo".into(),
            s(&demo_nan),
            "--weights".into(),
            "5".into(),
            "--out".into(),
            out_json.clone(),
        ],
        &["demo_nan.csv", "line 3", "not a finite number"],
        1,
    );
    let demo_time = write(root, "demo_time.csv", "t,x\n0,0\n0.5,1\n0.5,2\n");
    add(
        "dmp demo time",
        vec![
            "dmp".into(),
            "fit".into(),
            "--demo".into(),
            s(&demo_time),
            "--weights".into(),
            "5".into(),
            "--out".into(),
            out_json.clone(),
        ],
        &["demo_time.csv", "line 4", "increase strictly"],
        1,
    );
    let demo_short = write(root, "demo_short.csv", "t,x\n0,0\n1,1\n");
    add(
        "dmp demo too short",
        vec![
            "dmp".into(),
            "fit".into(),
            "--demo".into(),
            s(&demo_short),
            "--weights".into(),
            "5".into(),
            "--out".into(),
            out_json.clone(),
        ],
        &["demo_short.csv", "at least 3 samples"],
        1,
    );
    let demo_ok = write(root, "demo_ok.csv", "t,x,y\n0,0,0\n0.5,0.5,1\n1,1,0\n");
    add(
        "dmp one weight",
        vec![
            "dmp".into(),
            "fit".into(),
            "--demo".into(),
            s(&demo_ok),
            "--weights".into(),
            "1".into(),
            "--out".into(),
            out_json.clone(),
        ],
        &["--weights"],
        2,
    );
    let bad_dmp = write(
        root,
        "bad_dmp.json",
        r#"{"format": "sous.dmp/1", "names": ["x"], "execution_time": 1.0, "params": {"alpha_y": 25, "beta_y": 6.25, "alpha_z": 4.6, "overlap": 0.8}, "weights": [[1, 2], [3, 4]], "start": [0], "goal": [1]}"#,
    );
    add(
        "dmp file inconsistent",
        vec![
            "dmp".into(),
            "rollout".into(),
            "--dmp".into(),
            s(&bad_dmp),
            "--out".into(),
            s(&root.join("t.csv")),
        ],
        &["bad_dmp.json", "dimensions"],
        1,
    );
    let not_dmp = write(root, "not_dmp.json", r#"{"format": "sous.dmp/1"}"#);
    add(
        "dmp file incomplete",
        vec![
            "dmp".into(),
            "rollout".into(),
            "--dmp".into(),
            s(&not_dmp),
            "--out".into(),
            s(&root.join("t.csv")),
        ],
        &["not_dmp.json", "missing field"],
        1,
    );

    // URDFs.
    let arm = format!("{}/assets/robots/sous_arm.urdf", env!("CARGO_MANIFEST_DIR"));
    let broken = write(root, "broken.urdf", "<robot name=\"r\"><link name=\"a\">");
    add(
        "urdf malformed",
        vec!["robot".into(), "info".into(), "--urdf".into(), s(&broken)],
        &["broken.urdf", "not a valid URDF"],
        1,
    );
    let orphan = write(
        root,
        "orphan.urdf",
        "<robot name=\"r\"><link name=\"a\"/><joint name=\"j\" type=\"fixed\"><parent link=\"a\"/><child link=\"zz\"/></joint></robot>",
    );
    add(
        "urdf missing link",
        vec!["robot".into(), "info".into(), "--urdf".into(), s(&orphan)],
        &["orphan.urdf", "joint 'j'", "'zz' does not exist"],
        1,
    );
    add(
        "urdf missing file",
        vec![
            "robot".into(),
            "info".into(),
            "--urdf".into(),
            s(&root.join("none.urdf")),
        ],
        &["none.urdf", "cannot read"],
        1,
    );
    add(
        "fk unknown joint",
        vec![
            "robot".into(),
            "fk".into(),
            "--urdf".into(),
            arm.clone(),
            "--joints".into(),
            "elbow=1".into(),
        ],
        &["no joint 'elbow'"],
        1,
    );
    add(
        "fk unknown link",
        vec![
            "robot".into(),
            "fk".into(),
            "--urdf".into(),
            arm.clone(),
            "--link".into(),
            "hnad".into(),
        ],
        &["sous_arm.urdf", "no link 'hnad'"],
        1,
    );
    add(
        "ik short pose",
        vec![
            "robot".into(),
            "ik".into(),
            "--urdf".into(),
            arm.clone(),
            "--link".into(),
            "grasp".into(),
            "--pose".into(),
            "0.5,0,0.3".into(),
        ],
        &["7 finite numbers"],
        1,
    );
    add(
        "ik unreachable strict",
        vec![
            "robot".into(),
            "ik".into(),
            "--urdf".into(),
            arm.clone(),
            "--link".into(),
            "grasp".into(),
            "--pose".into(),
            "3,0,0.3,0,1,0,0".into(),
            "--strict".into(),
        ],
        &["not reachable", "best effort"],
        1,
    );

    // Scenes.
    let kitchen = std::fs::read_to_string(format!(
        "{}/assets/scenes/kitchen.json",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let bad_scene = write(
        root,
        "scene_bad.json",
        &kitchen.replace("\"class\": \"cup\"", "\"class\": \"cpu\""),
    );
    add(
        "scene unknown class",
        vec!["scene".into(), "info".into(), s(&bad_scene)],
        &["scene_bad.json", "objects[3].class", "unknown noun 'cpu'"],
        1,
    );
    let trunc_scene = write(root, "scene_trunc.json", &kitchen[..200]);
    add(
        "scene truncated",
        vec!["scene".into(), "info".into(), s(&trunc_scene)],
        &["scene_trunc.json", "EOF"],
        1,
    );

    // Plans.
    let kitchen_path = format!("{}/assets/scenes/kitchen.json", env!("CARGO_MANIFEST_DIR"));
    add(
        "plan unknown task",
        vec![
            "plan".into(),
            "--scene".into(),
            kitchen_path.clone(),
            "--task".into(),
            "tea".into(),
            "--out".into(),
            s(&root.join("p.json")),
        ],
        &["kitchen.json", "no task 'tea'", "cereal"],
        1,
    );
    add(
        "plan unknown word",
        vec![
            "plan".into(),
            "--scene".into(),
            kitchen_path.clone(),
            "--steps".into(),
            "take bowel".into(),
            "--out".into(),
            s(&root.join("p.json")),
        ],
        &["unknown noun 'bowel'"],
        1,
    );
    add(
        "plan missing scene",
        vec![
            "plan".into(),
            "--scene".into(),
            s(&root.join("none.json")),
            "--task".into(),
            "cereal".into(),
            "--out".into(),
            s(&root.join("p.json")),
        ],
        &["none.json", "cannot read"],
        1,
    );

    // Lesson datasets.
    let no_lessons = root.join("no-lessons");
    fs::create_dir_all(no_lessons.join("sub")).unwrap();
    add(
        "data lessons none",
        vec![
            "data".into(),
            "lessons".into(),
            s(&no_lessons),
            "--jsonl".into(),
            s(&root.join("o.jsonl")),
        ],
        &["no-lessons", "no lesson.json"],
        1,
    );

    // Benchmarks.
    add(
        "bench run no data",
        vec![
            "bench".into(),
            "run".into(),
            "--data".into(),
            s(&root.join("no-bench")),
            "--out".into(),
            s(&root.join("results")),
        ],
        &["no-bench", "ego.jsonl", "cannot read"],
        1,
    );
    let thin = root.join("thin-bench");
    for style in ["ego", "web", "inhouse"] {
        write(
            &thin,
            &format!("{style}.jsonl"),
            &format!(
                "{{\"id\":\"{style}1\",\"video_id\":\"{style}1\",\"start_secs\":0.0,\"end_secs\":1.0,\"subtitle\":\"take cup\",\"actions\":\"take cup\",\"caption\":\"take the cup\",\"domain\":\"kitchen-bench\"}}\n"
            ),
        );
    }
    add(
        "bench run too few videos",
        vec![
            "bench".into(),
            "run".into(),
            "--data".into(),
            s(&thin),
            "--out".into(),
            s(&root.join("results")),
        ],
        &["thin-bench", "at least 6 in-house"],
        1,
    );
    add(
        "bench-data no tts",
        vec![
            "bench-data".into(),
            "generate".into(),
            "--out".into(),
            s(&root.join("kb")),
            "--espeak".into(),
            s(&root.join("no-espeak")),
        ],
        &["no-espeak", "espeak-ng"],
        1,
    );
    add(
        "bench epic no vocabulary",
        vec![
            "bench".into(),
            "epic".into(),
            "--epic-dir".into(),
            s(&root.join("no-epic")),
            "--csv".into(),
            s(&e),
            "--out".into(),
            s(&root.join("e")),
        ],
        &["no-epic", "EPIC_100_verb_classes.csv"],
        1,
    );
    cases
}

#[test]
fn bad_input_gives_one_clear_line_and_no_panic() {
    let dir = tempfile::tempdir().unwrap();
    let cases = cases(dir.path());
    // A good demonstration fitted, then rolled out with a goal of the wrong size.
    let demo = write(
        dir.path(),
        "demo_good.csv",
        "t,x,y\n0,0,0\n0.5,0.5,1\n1,1,0\n",
    );
    let dmp = dir.path().join("good.json");
    sous()
        .args([
            "dmp",
            "fit",
            "--demo",
            &s(&demo),
            "--weights",
            "4",
            "--out",
            &s(&dmp),
        ])
        .assert()
        .success();
    let out = sous()
        .args([
            "dmp",
            "rollout",
            "--dmp",
            &s(&dmp),
            "--goal",
            "1,2,3",
            "--out",
            &s(&dir.path().join("t.csv")),
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("start and goal need 2 values"));
    assert!(cases.len() >= 30, "{} cases", cases.len());
    for case in &cases {
        let out = sous().args(&case.args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        let code = out.status.code();
        assert_eq!(
            code,
            Some(case.code),
            "{}: exit {code:?}, stderr:\n{stderr}",
            case.name
        );
        assert!(
            !stderr.contains("panicked"),
            "{}: panicked:\n{stderr}",
            case.name
        );
        for e in &case.expect {
            assert!(
                stderr.contains(e.as_str()),
                "{}: stderr lacks {e:?}:\n{stderr}",
                case.name
            );
        }
        if case.code == 1 {
            assert_eq!(
                stderr.trim().lines().count(),
                1,
                "{}: one line expected:\n{stderr}",
                case.name
            );
            assert!(stderr.starts_with("error: "), "{}: {stderr}", case.name);
        }
    }
}
