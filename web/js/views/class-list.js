/**
 * A pasted class list or a CSV file as accounts to create: one person a line, "username,
 * display name" (comma, semicolon or tab), or just a name, from which a username is made
 * ("Ana López" -> "ana.lopez"). A header line ("username, ...") is skipped. Pure functions.
 */

const USERNAME = /^[A-Za-z0-9_.@-]{3,64}$/;

/** "Ana López" -> "ana.lopez". @param {string} name */
export function usernameFrom(name) {
  return name
    .normalize("NFD")
    .replace(/[\u0300-\u036f]/g, "")
    .toLowerCase()
    .trim()
    .replace(/\s+/g, ".")
    .replace(/[^a-z0-9_.@-]/g, "")
    .slice(0, 64);
}

/** One CSV line's cells (double quotes may wrap a cell with a comma in it). @param {string} line */
function cells(line) {
  const out = [];
  let cell = "";
  let quoted = false;
  for (const char of line) {
    if (char === '"') quoted = !quoted;
    else if (!quoted && [",", ";", "\t"].includes(char)) {
      out.push(cell.trim());
      cell = "";
    } else cell += char;
  }
  out.push(cell.trim());
  return out;
}

/**
 * @param {string} text
 * @returns {{people: {username: string, display_name: string | null}[], problems: string[]}}
 *   problems name the line ("line 3: ...")
 */
export function parseClassList(text) {
  const people = [];
  const problems = [];
  const lines = text.split(/\r?\n/);
  lines.forEach((line, index) => {
    if (!line.trim()) return;
    const [first, second = ""] = cells(line);
    if (index === 0 && /^(user ?name|login)$/i.test(first)) return; // a header
    let username = first;
    let displayName = second || null;
    if (!second && !USERNAME.test(first)) {
      displayName = first;
      username = usernameFrom(first);
    }
    if (!USERNAME.test(username)) {
      problems.push(`line ${index + 1}: "${first}" is not a username (3 to 64 letters, digits or . _ @ -)`);
      return;
    }
    people.push({ username, display_name: displayName });
  });
  return { people, problems };
}
